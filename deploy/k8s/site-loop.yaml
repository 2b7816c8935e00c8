# The site loop, unattended: the servers log every frame to the `tpose-log` volume and serve the
# model file on the `tpose-models` volume (deployment.yaml, configmap.yaml); every hour the
# `tpose-adapt` job fine-tunes that model on the log with rehearsal of the model's own training
# data (on the read-only `tpose-data` volume), gates it offline (the log's recent part and the
# model's old sites) and leaves a passing candidate as adapt/passed.onnx beside it. The servers
# load that file as a shadow (configmap.yaml, [shadow]), score it on live traffic and promote it,
# or roll it back, by themselves (README, "The site loop").
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: tpose-models
  namespace: tpose
spec:
  # Every replica reads it (and the one that promotes writes it); the job writes candidates.
  accessModes: [ReadWriteMany]
  resources:
    requests: { storage: 1Gi }
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: tpose-log
  namespace: tpose
spec:
  # Every replica writes its own files (named by replica); the job reads them all.
  accessModes: [ReadWriteMany]
  resources:
    requests: { storage: 20Gi }
---
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: tpose-data
  namespace: tpose
spec:
  # The data the served model was trained on (its metadata names them), for rehearsal.
  accessModes: [ReadOnlyMany]
  resources:
    requests: { storage: 5Gi }
---
apiVersion: batch/v1
kind: CronJob
metadata:
  name: tpose-adapt
  namespace: tpose
  labels: { app.kubernetes.io/name: tpose-adapt }
spec:
  schedule: "0 * * * *"
  # A run that outlasts the hour is not doubled; it trains nothing when the log has not grown.
  concurrencyPolicy: Forbid
  startingDeadlineSeconds: 600
  successfulJobsHistoryLimit: 3
  failedJobsHistoryLimit: 3
  jobTemplate:
    spec:
      backoffLimit: 1
      activeDeadlineSeconds: 3300
      template:
        metadata:
          labels: { app.kubernetes.io/name: tpose-adapt }
        spec:
          restartPolicy: Never
          automountServiceAccountToken: false
          securityContext:
            runAsNonRoot: true
            runAsUser: 10001
            runAsGroup: 10001
            fsGroup: 10001
            seccompProfile: { type: RuntimeDefault }
          containers:
            - name: adapt
              image: tpose-train:latest
              imagePullPolicy: IfNotPresent
              args:
                - adapt
                - --log
                - /var/lib/tpose/log
                - --served
                - /var/lib/tpose/models/serving.onnx
                - --out
                - /var/lib/tpose/models/adapt
              env:
                - { name: TPOSE_DATA, value: /data }
              resources:
                requests: { cpu: "2", memory: 2Gi }
                limits: { cpu: "2", memory: 6Gi }
              securityContext:
                readOnlyRootFilesystem: true
                allowPrivilegeEscalation: false
                privileged: false
                capabilities: { drop: ["ALL"] }
              volumeMounts:
                - { name: log, mountPath: /var/lib/tpose/log, readOnly: true }
                - { name: models, mountPath: /var/lib/tpose/models }
                - { name: data, mountPath: /data, readOnly: true }
          volumes:
            - name: log
              persistentVolumeClaim: { claimName: tpose-log }
            - name: models
              persistentVolumeClaim: { claimName: tpose-models }
            - name: data
              persistentVolumeClaim: { claimName: tpose-data, readOnly: true }
