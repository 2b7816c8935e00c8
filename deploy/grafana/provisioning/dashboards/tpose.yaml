# Loads deploy/grafana/dashboards/ (mounted at /var/lib/grafana/dashboards) into Grafana.
apiVersion: 1
providers:
  - name: tpose
    folder: tpose
    type: file
    allowUiUpdates: false
    options:
      path: /var/lib/grafana/dashboards
