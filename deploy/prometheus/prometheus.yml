# Prometheus scraping tpose (compose.yaml mounts this file). The test (tests/deploy.rs) runs
# Debian's prometheus with this file, rewriting only the target and the intervals.
global:
  scrape_interval: 5s
  evaluation_interval: 5s
scrape_configs:
  - job_name: tpose
    metrics_path: /metrics
    static_configs:
      - targets: ["tpose:9090"]
