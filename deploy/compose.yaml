# One tpose server and Prometheus scraping it:  podman-compose -f deploy/compose.yaml up
# (or docker compose). gRPC on localhost:50051, Prometheus on localhost:9091.
services:
  tpose:
    build:
      context: ..
      dockerfile: deploy/Dockerfile
    image: tpose:latest
    environment:
      TPOSE_REPLICA_ID: tpose-compose
      TPOSE_SHUTDOWN_GRACE_S: "10"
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
