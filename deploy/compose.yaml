# One tpose server, Prometheus scraping it, Grafana showing it, the ROS 2 bridge as a sidecar, and
# the site loop's job learning from the server's deployment log (README, "The site loop"):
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
      # The site loop: every frame to the log volume; the served model is the file on the models
      # volume (polled), and what the job leaves beside it is scored in shadow.
      TPOSE_LOG__DIR: /var/lib/tpose/log
      TPOSE_MODELS_WATCH_S: "30"
      TPOSE_SHADOW__CANDIDATE: /var/lib/tpose/models/adapt/passed.onnx
    command: ["--model", "default=/var/lib/tpose/models/serving.onnx"]
    volumes:
      - models:/var/lib/tpose/models
      - log:/var/lib/tpose/log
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
    depends_on:
      tpose-seed: { condition: service_completed_successfully }
  # An empty models volume gets the shipped default model, once.
  tpose-seed:
    build:
      context: ..
      dockerfile: deploy/adapt.Dockerfile
    image: tpose-train:latest
    entrypoint: ["sh", "-c", "test -f /var/lib/tpose/models/serving.onnx || tpose-train promote /opt/tpose/models/default.onnx /var/lib/tpose/models/serving.onnx"]
    volumes:
      - models:/var/lib/tpose/models
  # The site loop's job, every hour: a candidate trained from the log with rehearsal of the
  # served model's own data (TPOSE_DATA on the host, default ../shared/data beside the repo),
  # gated offline, left as adapt/passed.onnx for the server's shadow.
  tpose-adapt:
    image: tpose-train:latest
    command: ["adapt", "--log", "/var/lib/tpose/log", "--served", "/var/lib/tpose/models/serving.onnx",
              "--out", "/var/lib/tpose/models/adapt", "--every-s", "3600"]
    volumes:
      - log:/var/lib/tpose/log:ro
      - models:/var/lib/tpose/models
      - ${TPOSE_DATA:-../../shared/data}:/data:ro
    read_only: true
    restart: unless-stopped
    depends_on:
      tpose-seed: { condition: service_completed_successfully }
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
volumes:
  models: {}
  log: {}
secrets:
  tokens.toml: { file: ./secrets/tokens.toml }
  server.crt: { file: ./secrets/server.crt }
  server.key: { file: ./secrets/server.key }
  ca.crt: { file: ./secrets/ca.crt }
  robot-7.token: { file: ./secrets/robot-7.token }
