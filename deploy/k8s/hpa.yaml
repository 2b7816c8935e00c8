# Scale on CPU: inference is CPU-bound (benches/results). Scaling moves only the keys of the
# added or removed pod (consistent hashing); those clients re-warm.
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: tpose
  namespace: tpose
spec:
  scaleTargetRef: { apiVersion: apps/v1, kind: Deployment, name: tpose }
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target: { type: Utilization, averageUtilization: 60 }
  behavior:
    # Scaling down costs sessions a re-warm: do it slowly.
    scaleDown:
      stabilizationWindowSeconds: 300
      policies: [{ type: Pods, value: 1, periodSeconds: 120 }]
