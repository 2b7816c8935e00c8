# The server's configuration file (README, "Configuration"); mounted at /etc/tpose/tpose.toml.
apiVersion: v1
kind: ConfigMap
metadata:
  name: tpose-config
  namespace: tpose
data:
  tpose.toml: |
    listen = "0.0.0.0:50051"
    metrics_listen = "0.0.0.0:9090"
    log_format = "json"
    # Two cores per pod (deployment.yaml's CPU request): two inference threads.
    inference_threads = 2
    # In-flight frames get this long after SIGTERM; terminationGracePeriodSeconds is longer.
    shutdown_grace_s = 10.0
    track_ttl_s = 10.0
    horizon_steps = 12
    samples = 20
    # The model file on the models volume (seeded with the shipped default), polled for changes.
    models_watch_s = 30.0
    [[models]]
    name = "default"
    path = "/var/lib/tpose/models/serving.onnx"

    [limits]
    max_sessions = 256
    max_tracks_per_session = 256

    # Every call but health needs a bearer token of the tokens Secret (secret.yaml); a pod whose
    # Secret holds no client refuses to start rather than serve everyone.
    [auth]
    required = true
    tokens_file = "/etc/tpose/secrets/tokens.toml"

    # The Secret `tpose-tls` (kubernetes.io/tls: tls.crt, tls.key), e.g. from cert-manager.
    [tls]
    cert = "/etc/tpose/tls/tls.crt"
    key = "/etc/tpose/tls/tls.key"

    # Every frame to the log volume, which the site loop's job learns from (site-loop.yaml).
    [log]
    dir = "/var/lib/tpose/log"

    # What the job leaves there is scored in shadow and promoted (or rolled back) by live numbers.
    [shadow]
    candidate = "/var/lib/tpose/models/adapt/passed.onnx"
