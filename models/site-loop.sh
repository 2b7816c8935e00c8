#!/usr/bin/env bash
# The site loop's job, once, on ATC (a site the ETH/UCY model never saw): serve
# models/default-eth-ucy.onnx with the deployment log on; replay ATC's training hours through the
# real server with a real client (models/atc_replay.py; the held-out persons are not replayed);
# run `tpose-train adapt --promote` on the log (fine-tune with rehearsal of the served model's
# ETH/UCY data, the two gates); then score the served model before and after on the held-out ATC
# persons and on ETH/UCY's test scenes (forgetting), against constant velocity.
#
# Usage: models/site-loop.sh [OUT]   (default target/site-loop; results in models/site-loop/)
set -euo pipefail
cd "$(dirname "$0")/.."
DATA="${TPOSE_DATA:-../shared/data}"
export TPOSE_DATA="$DATA"
OUT="${1:-target/site-loop}"
RES=models/site-loop
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target}"
cargo build --release --locked --bin tpose-server --bin tpose-train
BIN="$CARGO_TARGET_DIR/release"
PY="$(tests/py/venv.sh)"
rm -rf "$OUT" && mkdir -p "$OUT" "$RES"
cp models/default-eth-ucy.onnx "$OUT/serving.onnx"
PORT=$((20000 + RANDOM % 20000))
"$BIN/tpose-server" --listen "127.0.0.1:$PORT" --metrics-listen "" \
  --model "default=$OUT/serving.onnx" --set "log.dir=$OUT/log" --set log.queue=65536 2> "$OUT/server.log" &
SERVER=$!
trap 'kill $SERVER 2>/dev/null || true' EXIT
until "$BIN/tpose-server" healthcheck "127.0.0.1:$PORT" 2>/dev/null; do sleep 0.2; done
echo "== replay" >&2
"$PY" models/atc_replay.py "127.0.0.1:$PORT" $(ls "$DATA"/atc/atc-1024-*_train.csv | sort -t- -k3 -n) > "$OUT/replay.jsonl"
sleep 3
kill $SERVER; wait $SERVER 2>/dev/null || true

echo "== adapt" >&2
"$BIN/tpose-train" adapt --log "$OUT/log" --served "$OUT/serving.onnx" --out "$OUT/adapt" --promote \
  > "$OUT/verdict.json" 2> "$OUT/adapt.log"

echo "== held-out ATC persons and ETH/UCY's test scenes" >&2
ATC=(--data "$DATA/atc" --format atc --dt 0.4 --val-fraction 0.2 --part val --obs 8 --pred 12 --json)
"$BIN/tpose-train" eval "${ATC[@]}" --predictor cv --samples 0 > "$OUT/atc-cv.json"
"$BIN/tpose-train" eval "${ATC[@]}" --predictor models/default-eth-ucy.onnx --samples 20 > "$OUT/atc-before.json"
"$BIN/tpose-train" eval "${ATC[@]}" --predictor "$OUT/serving.onnx" --samples 20 > "$OUT/atc-after.json"
ETH=(--dt 0.4 --obs 8 --pred 12 --json --site eth-ucy --site-part test)
"$BIN/tpose-train" eval "${ETH[@]}" --predictor cv --samples 0 > "$OUT/eth-cv.json"
"$BIN/tpose-train" eval "${ETH[@]}" --predictor models/default-eth-ucy.onnx --samples 20 > "$OUT/eth-before.json"
"$BIN/tpose-train" eval "${ETH[@]}" --predictor "$OUT/serving.onnx" --samples 20 > "$OUT/eth-after.json"
"$PY" models/site_loop_report.py "$OUT" > "$RES/results.md"
cat "$RES/results.md"
