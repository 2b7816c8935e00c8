#!/usr/bin/env bash
# The site loop on ATC, a site the ETH/UCY models never saw, run by hand as one turn of the
# unattended job: serve default-eth-ucy.onnx (the default before the generalist, which has seen
# ATC's training persons) with the deployment log on; replay ATC's training hours through the
# real server with a real client (models/atc_replay.py: wall clock compressed, ATC's own stamps;
# the persons held out by the loaders' hash are not replayed); run the site loop's job on the
# log (`tpose-train adapt`: fine-tuning with rehearsal of the served model's own data, gated on
# the log's most recent 20 % and on the served model's validation parts), and the same job on
# the log's first 1, 2, 4 hours (a learning curve); train one model from scratch on the log as a
# baseline and compare it the same way; promote the job's candidate while a stream is open (it
# sees the new version without reconnecting; the live accuracy metrics show both versions);
# score every model on the held-out persons, per horizon at the server's 0.4 s step.
# The job's recipe is adapt's defaults (trainer/README.md, "Unattended"); this script adds no
# training of its own but the from-scratch baseline.
#
# Usage: models/site-adapt.sh [OUT]   (default target/site-adapt; results in models/site/)
set -euo pipefail
cd "$(dirname "$0")/.."
DATA="${TPOSE_DATA:-../shared/data}"
export TPOSE_DATA="$DATA"
OUT="${1:-target/site-adapt}"
SITE=models/site
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target}"
cargo build --release --locked --bin tpose-server --bin tpose-train
BIN="$CARGO_TARGET_DIR/release"
PY="$(tests/py/venv.sh)"
rm -rf "$OUT" && mkdir -p "$OUT" "$SITE"
cp models/default-eth-ucy.onnx "$OUT/serving.onnx"
PORT=$((20000 + RANDOM % 20000)); MPORT=$((PORT + 1))
"$BIN/tpose-server" --listen "127.0.0.1:$PORT" --metrics-listen "127.0.0.1:$MPORT" \
  --model "default=$OUT/serving.onnx" --set "log.dir=$OUT/log" --set models_watch_s=1 \
  --set log.queue=65536 2> "$OUT/server.log" &
SERVER=$!
trap 'kill $SERVER 2>/dev/null || true' EXIT
until "$BIN/tpose-server" healthcheck "127.0.0.1:$PORT" 2>/dev/null; do sleep 0.2; done

HOURS=$(ls "$DATA"/atc/atc-1024-*_train.csv | sort -t- -k3 -n)
echo "== replay" >&2
"$PY" models/atc_replay.py "127.0.0.1:$PORT" $HOURS > "$OUT/replay.jsonl"
# Past two flushes of the log (log.flush_s = 1): every replayed frame is in a finished chunk.
sleep 3
curl -s "127.0.0.1:$MPORT/metrics" > "$OUT/metrics-before.txt"

# A turn's candidate: passed.onnx when it passed both gates, else candidate.onnx.
candidate() { if [ -f "$1/passed.onnx" ]; then echo "$1/passed.onnx"; else echo "$1/candidate.onnx"; fi; }
echo "== the site loop's job on the log (tpose-train adapt)" >&2
"$BIN/tpose-train" adapt --log "$OUT/log" --served "$OUT/serving.onnx" --out "$OUT/adapt" \
  --min-new-tracks 1 > "$OUT/verdict.json" 2> "$OUT/adapt.log"
for h in 1 2 4; do
  "$BIN/tpose-train" adapt --log "$OUT/log" --served "$OUT/serving.onnx" --out "$OUT/adapt-${h}h" \
    --min-new-tracks 1 --log-hours "$h" > "$OUT/verdict-${h}h.json" 2>> "$OUT/adapt.log"
done
echo "== a baseline: from scratch on the log's older 80 %, compared on its most recent 20 %" >&2
"$BIN/tpose-train" train --format mcap --data "$OUT/log" --quiet --stride 10 --val-windows 3000 \
  --seed 0 --variant pose --layers 1 --hidden 64 --rollout-steps 12 --rollout-weight 30 --rotate \
  --base-window 6 --base-gate -0.05 --weight-average 0.98 --dt 0.4 --epochs 14 --epochs2 6 \
  --patience 5 --out "$OUT/scratch.onnx" > "$OUT/scratch.json"
set +e
"$BIN/tpose-train" compare --current "$OUT/serving.onnx" --candidate "$OUT/scratch.onnx" \
  --data "$OUT/log" --format mcap > "$OUT/compare-scratch.json"
echo "scratch: compare exit $?" >&2
set -e

ADAPTED="$(candidate "$OUT/adapt")"
echo "== promote the job's candidate under an open stream (as adapt --promote does)" >&2
LAST=$(echo "$HOURS" | tail -1)
"$PY" models/atc_replay.py "127.0.0.1:$PORT" "$LAST" --pace 40 > "$OUT/replay-promote.jsonl" &
REPLAY=$!
sleep 20
if [ -f "$OUT/adapt/passed.onnx" ]; then
  "$BIN/tpose-train" promote "$ADAPTED" "$OUT/serving.onnx"
else
  echo "the job's candidate did not pass its gates: nothing promoted" >&2
fi
wait $REPLAY
curl -s "127.0.0.1:$MPORT/metrics" > "$OUT/metrics-after.txt"

echo "== held-out ATC persons, 8 → 12 at 0.4 s" >&2
EVAL=(--data "$DATA/atc" --format atc --dt 0.4 --val-fraction 0.2 --part val --obs 8 --pred 12 --json)
"$BIN/tpose-train" eval "${EVAL[@]}" --predictor cv --samples 0 > "$OUT/eval-cv.json"
for m in default:models/default-eth-ucy.onnx finetuned:"$ADAPTED" scratch:"$OUT/scratch.onnx" \
  finetuned-1h:"$(candidate "$OUT/adapt-1h")" finetuned-2h:"$(candidate "$OUT/adapt-2h")" \
  finetuned-4h:"$(candidate "$OUT/adapt-4h")"; do
  "$BIN/tpose-train" eval "${EVAL[@]}" --predictor "${m#*:}" --samples 20 > "$OUT/eval-${m%%:*}.json"
done
cp "$ADAPTED" "$SITE/atc-adapted.onnx"
cp "$OUT/verdict.json" "$SITE/atc-adapted.verdict.json"
"$PY" models/site_report.py "$OUT" "$SITE"
echo "results: $SITE/results.md, $SITE/learning-curve.svg" >&2
