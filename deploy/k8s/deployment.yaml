# tpose replicas. Sessions hold LSTM state: a front proxy pins each client to one pod by the
# `x-session-key` header (deploy/envoy, deploy/nginx); losing a pod costs its clients a reconnect
# with re-warm, not their tracks (deploy/README.md).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: tpose
  namespace: tpose
  labels: { app.kubernetes.io/name: tpose }
spec:
  replicas: 2
  selector:
    matchLabels: { app.kubernetes.io/name: tpose }
  strategy:
    type: RollingUpdate
    rollingUpdate: { maxUnavailable: 0, maxSurge: 1 }
  template:
    metadata:
      labels: { app.kubernetes.io/name: tpose }
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9090"
    spec:
      # Longer than shutdown_grace_s (10 s in configmap.yaml) plus the readiness probe's period,
      # so the drain finishes before the kubelet's SIGKILL.
      terminationGracePeriodSeconds: 20
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile: { type: RuntimeDefault }
      # An empty models volume gets the shipped default (the site loop's job replaces it).
      initContainers:
        - name: seed-models
          image: tpose-train:latest
          imagePullPolicy: IfNotPresent
          command: ["sh", "-c", "test -f /var/lib/tpose/models/serving.onnx || tpose-train promote /opt/tpose/models/default.onnx /var/lib/tpose/models/serving.onnx"]
          securityContext:
            readOnlyRootFilesystem: true
            allowPrivilegeEscalation: false
            capabilities: { drop: ["ALL"] }
          volumeMounts:
            - { name: models, mountPath: /var/lib/tpose/models }
      containers:
        - name: tpose
          image: tpose:latest
          imagePullPolicy: IfNotPresent
          args: ["--config", "/etc/tpose/tpose.toml"]
          env:
            - name: TPOSE_REPLICA_ID
              valueFrom: { fieldRef: { fieldPath: metadata.name } }
          ports:
            - { name: grpc, containerPort: 50051, protocol: TCP }
            - { name: metrics, containerPort: 9090, protocol: TCP }
          # The gRPC port speaks TLS, which the kubelet's native gRPC probes cannot: the probes
          # read /healthz on the metrics port, which says what grpc.health.v1 says (503 until
          # the model loaded and a test step passed, and again from SIGTERM on).
          startupProbe:
            httpGet: { port: metrics, path: /healthz }
            periodSeconds: 2
            failureThreshold: 30
          livenessProbe:
            httpGet: { port: metrics, path: /healthz }
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          readinessProbe:
            httpGet: { port: metrics, path: /healthz }
            periodSeconds: 5
            timeoutSeconds: 2
            failureThreshold: 1
          resources:
            requests: { cpu: "2", memory: 256Mi }
            limits: { cpu: "2", memory: 1Gi }
          securityContext:
            readOnlyRootFilesystem: true
            allowPrivilegeEscalation: false
            privileged: false
            capabilities: { drop: ["ALL"] }
          volumeMounts:
            - { name: config, mountPath: /etc/tpose, readOnly: true }
            - { name: tokens, mountPath: /etc/tpose/secrets, readOnly: true }
            - { name: tls, mountPath: /etc/tpose/tls, readOnly: true }
            # The site loop (site-loop.yaml): the served model file and its shadow candidate,
            # and the deployment log.
            - { name: models, mountPath: /var/lib/tpose/models }
            - { name: log, mountPath: /var/lib/tpose/log }
      volumes:
        - name: config
          configMap: { name: tpose-config }
        - name: tokens
          secret: { secretName: tpose-tokens }
        - name: tls
          secret: { secretName: tpose-tls }
        - name: models
          persistentVolumeClaim: { claimName: tpose-models }
        - name: log
          persistentVolumeClaim: { claimName: tpose-log }
