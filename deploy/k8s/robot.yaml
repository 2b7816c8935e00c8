# tpose on the robot's own computer (k3s, microk8s): one pod, the server and the ROS 2 bridge as
# its second container (README, "ROS 2"). Not the fleet's deployment.yaml: the bridge speaks DDS,
# whose discovery multicasts on the robot's network, so the pod is on the host's network
# (hostNetwork) and there is one per robot; two bridges on one DDS domain would publish every
# prediction twice. Inside the pod the bridge reaches the server on loopback, where the server
# alone listens, so neither TLS nor tokens are needed there.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: tpose-robot
  namespace: tpose
  labels: { app.kubernetes.io/name: tpose-robot }
spec:
  replicas: 1
  selector:
    matchLabels: { app.kubernetes.io/name: tpose-robot }
  # Never two pods at once (the old one's bridge would publish beside the new one's).
  strategy: { type: Recreate }
  template:
    metadata:
      labels: { app.kubernetes.io/name: tpose-robot }
    spec:
      hostNetwork: true
      dnsPolicy: ClusterFirstWithHostNet
      terminationGracePeriodSeconds: 20
      automountServiceAccountToken: false
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile: { type: RuntimeDefault }
      containers:
        - name: tpose
          image: tpose:latest
          imagePullPolicy: IfNotPresent
          env:
            - { name: TPOSE_REPLICA_ID, value: tpose-robot }
            - { name: TPOSE_LISTEN, value: "127.0.0.1:50051" }
            # The kubelet probes the node's address on the host network.
            - { name: TPOSE_METRICS_LISTEN, value: "0.0.0.0:9090" }
            - { name: TPOSE_SHUTDOWN_GRACE_S, value: "10" }
          ports:
            - { name: metrics, containerPort: 9090, protocol: TCP }
          startupProbe:
            httpGet: { port: metrics, path: /healthz }
            periodSeconds: 2
            failureThreshold: 30
          livenessProbe:
            httpGet: { port: metrics, path: /healthz }
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          resources:
            requests: { cpu: "1", memory: 128Mi }
            limits: { cpu: "2", memory: 512Mi }
          securityContext:
            readOnlyRootFilesystem: true
            allowPrivilegeEscalation: false
            capabilities: { drop: ["ALL"] }
        - name: tpose-ros2
          image: tpose-ros2:latest
          imagePullPolicy: IfNotPresent
          env:
            - { name: TPOSE_ROS2__SERVER, value: "http://127.0.0.1:50051" }
            # This robot's name: its ROS node's name (letters, digits, _) and x-session-key.
            - { name: TPOSE_ROS2__ROBOT, value: robot_1 }
            - { name: TPOSE_ROS2__DOMAIN_ID, value: "0" }
            - { name: TPOSE_ROS2__INPUT_TOPIC, value: /spencer/perception/tracked_persons }
          resources:
            requests: { cpu: 100m, memory: 64Mi }
            limits: { cpu: "1", memory: 256Mi }
          securityContext:
            readOnlyRootFilesystem: true
            allowPrivilegeEscalation: false
            capabilities: { drop: ["ALL"] }
