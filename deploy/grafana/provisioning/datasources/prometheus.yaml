# The compose file's Prometheus as Grafana's default data source (compose.yaml mounts this).
apiVersion: 1
datasources:
  - name: Prometheus
    type: prometheus
    uid: prometheus
    access: proxy
    url: http://prometheus:9090
    isDefault: true
