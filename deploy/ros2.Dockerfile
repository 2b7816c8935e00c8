# tpose-ros2 image: the ROS 2 bridge alone (README, "ROS 2"); it calls a tpose server over gRPC.
#   buildah bud -f deploy/ros2.Dockerfile -t tpose-ros2:latest .   (or docker build -f …)
# Configuration through TPOSE_ROS2__* variables. DDS discovery multicasts on the robot's network:
# run it on the host's network (compose: network_mode host; Kubernetes: hostNetwork).

FROM rust:1.95-slim-bookworm AS build
WORKDIR /src
COPY . .
RUN --mount=type=cache,target=/src/target \
    cargo build --release --locked -p tpose-ros2 --bin tpose-ros2 \
    && install -s -m 0755 target/release/tpose-ros2 /usr/local/bin/tpose-ros2

FROM debian:bookworm-slim
RUN groupadd --gid 10001 tpose \
    && useradd --uid 10001 --gid tpose --no-create-home --home-dir /nonexistent --shell /usr/sbin/nologin tpose
COPY --from=build /usr/local/bin/tpose-ros2 /usr/local/bin/tpose-ros2
WORKDIR /opt/tpose
ENV RUST_LOG=info,rustdds=warn,ros2_client=warn
USER 10001:10001
STOPSIGNAL SIGTERM
ENTRYPOINT ["/usr/local/bin/tpose-ros2"]
