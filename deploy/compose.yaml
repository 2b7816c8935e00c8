# One tpose server, Prometheus scraping it, Grafana showing it, and the ROS 2 bridge as a sidecar:
#   podman-compose -f deploy/compose.yaml up   (or docker compose)
# gRPC with TLS and bearer tokens on localhost:50051, Prometheus on localhost:9091, Grafana on
# localhost:3000. The secrets are files of deploy/secrets/ that you make (its README says how);
# without a client in tokens.toml the server refuses to start.
services:
  tpose:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    image: tpose:latest
    environment:
      TPOSE_REPLICA_ID: tpose-compose
      TPOSE_SHUTDOWN_GRACE_S: "10"
      TPOSE_AUTH__REQUIRED: "true"
      TPOSE_AUTH__TOKENS_FILE: /run/secrets/tokens.toml
      TPOSE_TLS__CERT: /run/secrets/server.crt
      TPOSE_TLS__KEY: /run/secrets/server.key
    secrets: [tokens.toml, server.crt, server.key, ca.crt]
    # The image's own check speaks plaintext; this one trusts the CA that signed server.crt.
    healthcheck:
      test: ["CMD", "/usr/local/bin/tpose-server", "healthcheck", "--ca", "/run/secrets/ca.crt", "--domain", "localhost", "127.0.0.1:50051"]
      interval: 10s
      timeout: 3s
      start_period: 10s
      retries: 3
    ports:
      - "127.0.0.1:50051:50051"
    read_only: true
    stop_grace_period: 15s
    restart: unless-stopped
  prometheus:
    image: prom/prometheus:v2.53.0
    command: ["--config.file=/etc/prometheus/prometheus.yml"]
    volumes:
      - ./prometheus/prometheus.yml:/etc/prometheus/prometheus.yml:ro
    ports:
      - "127.0.0.1:9091:9090"
    depends_on: [tpose]
  # Grafana with Prometheus as its data source and the tpose dashboard (deploy/grafana/),
  # on localhost:3000 (first login admin / admin, then Grafana asks for a new password).
  grafana:
    image: grafana/grafana-oss:11.3.0
    volumes:
      - ./grafana/provisioning:/etc/grafana/provisioning:ro
      - ./grafana/dashboards:/var/lib/grafana/dashboards:ro
    ports:
      - "127.0.0.1:3000:3000"
    depends_on: [prometheus]
  # The bridge (README, "ROS 2"): on the host's network, where the robot's DDS traffic is, it
  # reaches the server through the port published on localhost, with TLS and its own token.
  tpose-ros2:
    build:
      context: ..
      dockerfile: deploy/ros2.Dockerfile
    image: tpose-ros2:latest
    network_mode: host
    environment:
      TPOSE_ROS2__SERVER: https://localhost:50051
      TPOSE_ROS2__TLS_CA: /run/secrets/ca.crt
      TPOSE_ROS2__TOKEN_FILE: /run/secrets/robot-7.token
      TPOSE_ROS2__ROBOT: robot_7
      TPOSE_ROS2__DOMAIN_ID: "0"
      TPOSE_ROS2__INPUT_TOPIC: /spencer/perception/tracked_persons
    secrets: [ca.crt, robot-7.token]
    read_only: true
    restart: unless-stopped
    depends_on:
      tpose: { condition: service_healthy }
secrets:
  tokens.toml: { file: ./secrets/tokens.toml }
  server.crt: { file: ./secrets/server.crt }
  server.key: { file: ./secrets/server.key }
  ca.crt: { file: ./secrets/ca.crt }
  robot-7.token: { file: ./secrets/robot-7.token }
