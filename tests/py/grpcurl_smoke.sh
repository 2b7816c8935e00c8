#!/usr/bin/env bash
# grpcurl smoke test against a running tpose-server, using server reflection only (no .proto).
# Usage: grpcurl_smoke.sh HOST:PORT GRPCURL
set -euo pipefail
# Checks read captured output through here-strings, not `echo | grep -q`: under pipefail, grep -q
# quitting at its first match can kill the echo with SIGPIPE and fail a check that held.
addr=$1
grpcurl=$2
fail() { echo "grpcurl smoke: $*" >&2; exit 1; }

services=$("$grpcurl" -plaintext "$addr" list)
grep -qx "tpose.v1.Predictor" <<< "$services" || fail "no tpose.v1.Predictor in: $services"
grep -qx "grpc.health.v1.Health" <<< "$services" || fail "no health service"
described=$("$grpcurl" -plaintext "$addr" describe tpose.v1.Predictor)
grep -q "rpc Track" <<< "$described" || fail "describe: $described"
health=$("$grpcurl" -plaintext -d '{"service": "tpose.v1.Predictor"}' "$addr" grpc.health.v1.Health/Check)
grep -q SERVING <<< "$health" || fail "health: $health"
info=$("$grpcurl" -plaintext "$addr" tpose.v1.Predictor/GetModelInfo)
grep -q '"variant": "pose"' <<< "$info" || fail "model info: $info"
pred=$("$grpcurl" -plaintext -d '{"track_id": "w", "options": {"horizon_steps": 4}, "history": [
  {"t": 0.0, "x": 0.0, "y": 0.0}, {"t": 0.4, "x": 0.5, "y": 0.0}, {"t": 0.8, "x": 1.0, "y": 0.0}]}' \
  "$addr" tpose.v1.Predictor/Predict)
[ "$(grep -c '"t":' <<< "$pred")" -eq 4 ] || fail "predict: $pred"
stream=$(printf '%s\n' '{"stamp": 0.0, "frame_id": "a", "poses": [{"track_id": "1", "x": 0, "y": 0}]}' \
  '{"stamp": 0.4, "frame_id": "b", "poses": [{"track_id": "1", "x": 0.5, "y": 0}, {"track_id": "2", "x": "NaN", "y": 0}]}' |
  "$grpcurl" -plaintext -d @ "$addr" tpose.v1.Predictor/Track)
grep -q '"frameId": "b"' <<< "$stream" || fail "stream: $stream"
grep -q 'CODE_INVALID_POSE' <<< "$stream" || fail "no in-band error in: $stream"
grep -q '"prediction"' <<< "$stream" || fail "no prediction in: $stream"
echo "grpcurl smoke: ok"
