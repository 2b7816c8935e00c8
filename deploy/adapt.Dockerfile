# tpose-train image: the site loop's job (`tpose-train adapt`) and the seed of the models volume.
#   buildah bud -f deploy/adapt.Dockerfile -t tpose-train:latest .   (or docker build -f …)
# It reads the deployment log and the served model from the volumes it shares with the servers
# and the training data the served model names (for rehearsal) from TPOSE_DATA (/data).

FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
COPY . .
# Only the trainer's package (and what it needs: burn, the deployment log's reader).
RUN --mount=type=cache,target=/src/target \
    cargo build --release --locked -p tpose-train --bin tpose-train \
    && install -s -m 0755 target/release/tpose-train /usr/local/bin/tpose-train

FROM debian:bookworm-slim
RUN groupadd --gid 10001 tpose \
    && useradd --uid 10001 --gid tpose --no-create-home --home-dir /nonexistent --shell /usr/sbin/nologin tpose
COPY --from=build /usr/local/bin/tpose-train /usr/local/bin/tpose-train
# The shipped models: what seeds an empty models volume.
COPY models/default.onnx models/default-eth-ucy.onnx /opt/tpose/models/
ENV TPOSE_DATA=/data \
    RUST_LOG=info
USER 10001:10001
ENTRYPOINT ["/usr/local/bin/tpose-train"]
