# Voluntary disruptions (node drains) take one pod at a time.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: tpose
  namespace: tpose
spec:
  maxUnavailable: 1
  selector:
    matchLabels: { app.kubernetes.io/name: tpose }
