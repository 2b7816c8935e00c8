#!/usr/bin/env bash
# The site loop on ATC, a site the ETH/UCY models never saw: serve default-eth-ucy.onnx (the
# default before the generalist, which has seen ATC's training persons) with the
# deployment log on; replay ATC's training hours through the real server with a real client
# (models/atc_replay.py: wall clock compressed, ATC's own stamps; the persons held out by the
# loaders' hash are not replayed); fine-tune the default model on the log and train one from
# scratch; compare each with the serving model on the log's most recent 20 %; promote the
# fine-tuned one while a stream is open (it sees the new version without reconnecting; the live
# accuracy metrics show both versions); score every model on the held-out persons, per horizon
# at the server's 0.4 s step, and a learning curve (1, 2, 4, all hours of log).
#
# Usage: models/site-adapt.sh [OUT]   (default target/site-adapt; results in models/site/)
set -euo pipefail
cd "$(dirname "$0")/.."
DATA="${TPOSE_DATA:-../shared/data}"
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

TRAIN=(--format mcap --data "$OUT/log" --quiet --stride 10 --val-windows 3000 --seed 0)
RECIPE=(--variant pose --layers 1 --hidden 64 --rollout-steps 12 --rollout-weight 30 --rotate
  --base-window 6 --base-gate -0.05 --weight-average 0.98)
echo "== fine-tune and from scratch, on the log's older 80 %" >&2
"$BIN/tpose-train" train "${TRAIN[@]}" --init models/default-eth-ucy.onnx --epochs 6 --epochs2 2 \
  --lr 0.0003 --lr2 0.0002 --patience 3 --rollout-steps 12 --rollout-weight 30 --rotate \
  --weight-average 0.98 --out "$OUT/finetuned.onnx" > "$OUT/finetuned.json"
"$BIN/tpose-train" train "${TRAIN[@]}" "${RECIPE[@]}" --dt 0.4 --epochs 14 --epochs2 6 \
  --patience 5 --out "$OUT/scratch.onnx" > "$OUT/scratch.json"
for h in 1 2 4; do
  "$BIN/tpose-train" train "${TRAIN[@]}" --init models/default-eth-ucy.onnx --epochs 6 --epochs2 2 \
    --lr 0.0003 --lr2 0.0002 --patience 3 --rollout-steps 12 --rollout-weight 30 --rotate \
    --weight-average 0.98 --log-hours "$h" --out "$OUT/finetuned-${h}h.onnx" > "$OUT/finetuned-${h}h.json"
done

echo "== compare on the log's most recent 20 %" >&2
for m in finetuned scratch; do
  set +e
  "$BIN/tpose-train" compare --current "$OUT/serving.onnx" --candidate "$OUT/$m.onnx" \
    --data "$OUT/log" --format mcap > "$OUT/compare-$m.json"
  echo "$m: compare exit $?" >&2
  set -e
done

echo "== promote the fine-tuned model under an open stream" >&2
LAST=$(echo "$HOURS" | tail -1)
"$PY" models/atc_replay.py "127.0.0.1:$PORT" "$LAST" --pace 40 > "$OUT/replay-promote.jsonl" &
REPLAY=$!
sleep 20
"$BIN/tpose-train" promote "$OUT/finetuned.onnx" "$OUT/serving.onnx"
wait $REPLAY
curl -s "127.0.0.1:$MPORT/metrics" > "$OUT/metrics-after.txt"

echo "== held-out ATC persons, 8 → 12 at 0.4 s" >&2
EVAL=(--data "$DATA/atc" --format atc --dt 0.4 --val-fraction 0.2 --part val --obs 8 --pred 12 --json)
"$BIN/tpose-train" eval "${EVAL[@]}" --predictor cv --samples 0 > "$OUT/eval-cv.json"
for m in default:models/default-eth-ucy.onnx finetuned:"$OUT/finetuned.onnx" scratch:"$OUT/scratch.onnx" \
  finetuned-1h:"$OUT/finetuned-1h.onnx" finetuned-2h:"$OUT/finetuned-2h.onnx" finetuned-4h:"$OUT/finetuned-4h.onnx"; do
  "$BIN/tpose-train" eval "${EVAL[@]}" --predictor "${m#*:}" --samples 20 > "$OUT/eval-${m%%:*}.json"
done
cp "$OUT/finetuned.onnx" "$SITE/atc-adapted.onnx"
"$PY" models/site_report.py "$OUT" "$SITE"
echo "results: $SITE/results.md, $SITE/learning-curve.svg" >&2
