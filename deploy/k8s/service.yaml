# `tpose`: one virtual address (metrics scraping, clients that hold one stream per connection).
# `tpose-headless`: one address per pod, for the pinning proxy (Envoy's STRICT_DNS cluster).
apiVersion: v1
kind: Service
metadata:
  name: tpose
  namespace: tpose
  labels: { app.kubernetes.io/name: tpose }
spec:
  selector: { app.kubernetes.io/name: tpose }
  ports:
    - { name: grpc, port: 50051, targetPort: grpc, appProtocol: kubernetes.io/h2c }
    - { name: metrics, port: 9090, targetPort: metrics }
---
apiVersion: v1
kind: Service
metadata:
  name: tpose-headless
  namespace: tpose
  labels: { app.kubernetes.io/name: tpose }
spec:
  clusterIP: None
  selector: { app.kubernetes.io/name: tpose }
  ports:
    - { name: grpc, port: 50051, targetPort: grpc, appProtocol: kubernetes.io/h2c }
