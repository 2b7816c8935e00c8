#!/usr/bin/env bash
# The online correction measured through the server: for each (model, held-out site) a real
# client (examples/site_replay.rs) streams the site's test people at their own stamps, default
# options, to a tpose-server serving that model with the correction on, and again with it off
# (the fitted radii and the model's own mean); scored client side over the last 70 % of the
# stream. Models: the leave-one-out models of models/cross-site.sh (each on the site it never
# saw) and the default on ATC's and L-CAS's test persons (new people at sites it was trained
# on). Then `tpose-train eval --online` (the same procedure offline, through core) on the
# same parts, and the learning curves.
#
# Usage: models/online.sh [CROSS_SITE_OUT]  (default target/cross-site, where cross-site.sh
# leaves its models; results in models/online/)
set -euo pipefail
cd "$(dirname "$0")/.."
export TPOSE_DATA="${TPOSE_DATA:-../shared/data}"
LOO="${1:-target/cross-site}"
RES=models/online
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target}"
for s in eth-ucy atc lcas; do
  [ -f "$LOO/loo-$s-files-long.onnx" ] || {
    echo "$LOO/loo-$s-files-long.onnx is missing: models/cross-site.sh $LOO trains it" >&2
    exit 1
  }
done
cargo build --release --locked --bin tpose-server --bin tpose-train --example site_replay
B="$CARGO_TARGET_DIR/release"
mkdir -p "$RES/raw"
PORT=50561
run() { # name, model, site, on|off
  local name=$1 model=$2 site=$3 on=$4
  local out="$RES/raw/$name-$on.json"
  [ -s "$out" ] && return
  echo "== $name ($on)" >&2
  local enabled=true; [ "$on" = off ] && enabled=false
  "$B/tpose-server" --listen 127.0.0.1:$PORT --metrics-listen "" --model "default=$model" \
    --set online.enabled=$enabled --set limits.max_tracks_per_session=4096 \
    --set limits.max_frame_poses=4096 --set track_ttl_s=3600 >/dev/null 2>&1 &
  local pid=$!
  for _ in $(seq 100); do "$B/tpose-server" healthcheck 127.0.0.1:$PORT 2>/dev/null && break; sleep 0.2; done
  "$B/examples/site_replay" "http://127.0.0.1:$PORT" "$site" test > "$out.tmp"
  kill "$pid"; wait "$pid" || true
  mv "$out.tmp" "$out"
}
for s in eth-ucy atc lcas; do
  for on in on off; do run "loo-$s" "$LOO/loo-$s-files-long.onnx" "$s" "$on"; done
done
for s in atc lcas; do
  for on in on off; do run "default-$s" models/default.onnx "$s" "$on"; done
done
# The same procedure offline (tpose_core::online::replay), with its learning curve.
for s in eth-ucy atc lcas; do
  out="$RES/raw/offline-loo-$s.json"
  [ -s "$out" ] || "$B/tpose-train" eval --online --json --site "$s" --site-part test \
    --predictor "$LOO/loo-$s-files-long.onnx" > "$out"
done
python3 models/online_report.py "$RES/raw" > "$RES/results.md"
echo "wrote $RES/results.md" >&2
