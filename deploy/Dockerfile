# tpose-server image: build in the Rust image, run on slim Debian as a non-root user.
#   buildah bud -f deploy/Dockerfile -t tpose:latest .      (or docker build -f deploy/Dockerfile .)
# Configuration through TPOSE_* variables (README, "Configuration"); ports 50051 (gRPC), 9090 (metrics).

FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
COPY . .
# Only the server's package is built (the trainer's crate and burn are not); the default models
# are compiled into the binary. `install -s` strips the symbols (the binary shrinks about tenfold).
RUN --mount=type=cache,target=/src/target \
    cargo build --release --locked -p tpose --bin tpose-server \
    && install -s -m 0755 target/release/tpose-server /usr/local/bin/tpose-server

FROM debian:bookworm-slim
RUN groupadd --gid 10001 tpose \
    && useradd --uid 10001 --gid tpose --no-create-home --home-dir /nonexistent --shell /usr/sbin/nologin tpose
COPY --from=build /usr/local/bin/tpose-server /usr/local/bin/tpose-server
WORKDIR /opt/tpose
ENV TPOSE_LISTEN=0.0.0.0:50051 \
    TPOSE_METRICS_LISTEN=0.0.0.0:9090 \
    TPOSE_LOG_FORMAT=json \
    RUST_LOG=info
EXPOSE 50051 9090
USER 10001:10001
STOPSIGNAL SIGTERM
HEALTHCHECK --interval=10s --timeout=3s --start-period=10s --retries=3 \
    CMD ["/usr/local/bin/tpose-server", "healthcheck", "127.0.0.1:50051"]
ENTRYPOINT ["/usr/local/bin/tpose-server"]
