# The clients' tokens, by their SHA-256 only (README, "Security and limits"). Make a token and
# its digest with
#   openssl rand -hex 32 > robot-7.token && tpose-server hash-token < robot-7.token
# and add a [[clients]] entry per client below (name: on every log line and metric label that
# concerns the client; its quota is quotas.clients.NAME). Until one is added the pods refuse to
# start (auth.required in configmap.yaml).
#
# TLS: the pods also mount the Secret `tpose-tls`, not shipped here (no key belongs in a
# repository):
#   kubectl -n tpose create secret tls tpose-tls --cert=server.crt --key=server.key
# or a cert-manager Certificate whose secretName is tpose-tls, for the names the clients dial
# (tpose.tpose.svc, tpose-headless.tpose.svc, the proxy's upstream name).
apiVersion: v1
kind: Secret
metadata:
  name: tpose-tokens
  namespace: tpose
type: Opaque
stringData:
  tokens.toml: |
    # [[clients]]
    # name = "robot-7"
    # sha256 = "<the 64 hex digits tpose-server hash-token printed>"
