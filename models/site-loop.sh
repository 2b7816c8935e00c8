#!/usr/bin/env bash
# The site loop, end to end on ATC (a site the ETH/UCY model never saw), time compressed: a server
# starts on models/default-eth-ucy.onnx with the deployment log and the shadow on; ATC's training
# hours are replayed through it in time order by a real client (models/atc_replay.py, which also
# scores the answers itself against the people's own rows; held-out persons are not replayed);
# after every JOB_EVERY replayed hours the job runs on the log (`tpose-train adapt`, no
# --promote: a passing candidate is left for the server's shadow, which promotes or rolls back
# by live numbers while the next hours stream). Then the served model at the end against the
# starting one on the held-out ATC persons and on ETH/UCY's test scenes (forgetting).
#
# Usage: models/site-loop.sh [OUT]   (default target/site-loop; results in models/site-loop/)
#   JOB_EVERY (1), ADAPT_FLAGS (extra flags of adapt), SHADOW_MIN (shadow.min_outcomes, 20000).
#   SWITCH=N: the site changes after hour N: ETH/UCY's six test scenes replace the later hours
#   (each a stream, its clock going on from ATC's), and results go to models/site-loop/switch.md
#   (those people replayed, no held-out scores at the end).
# The replay asks mean rollouts (one row a step), so the shadow's mean rollout costs as much as
# the served one, and the replay is time compressed: shadow.max_share is 1 here (all the cores
# the served work leaves; the default 0.25 is for a server that must keep most of them).
set -euo pipefail
cd "$(dirname "$0")/.."
DATA="${TPOSE_DATA:-../shared/data}"
export TPOSE_DATA="$DATA"
OUT="${1:-target/site-loop}"
RES=models/site-loop
JOB_EVERY="${JOB_EVERY:-1}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target}"
cargo build --release --locked --bin tpose-server --bin tpose-train
BIN="$CARGO_TARGET_DIR/release"
PY="$(tests/py/venv.sh)"
rm -rf "$OUT" && mkdir -p "$OUT/metrics" "$RES"
SWITCH="${SWITCH:-}"
echo "JOB_EVERY=$JOB_EVERY ADAPT_FLAGS=\"${ADAPT_FLAGS:-}\" SHADOW_MIN=${SHADOW_MIN:-20000}${SWITCH:+ SWITCH=$SWITCH} models/site-loop.sh" > "$OUT/settings.txt"
cp models/default-eth-ucy.onnx "$OUT/serving.onnx"
PORT=$((20000 + RANDOM % 20000)); MPORT=$((PORT + 1))
"$BIN/tpose-server" --listen "127.0.0.1:$PORT" --metrics-listen "127.0.0.1:$MPORT" \
  --model "default=$OUT/serving.onnx" --set "log.dir=$OUT/log" --set log.queue=65536 \
  --set models_watch_s=1 --set "shadow.candidate=$OUT/adapt/passed.onnx" \
  --set "shadow.min_outcomes=${SHADOW_MIN:-20000}" --set shadow.max_share=1 > "$OUT/server.log" 2>&1 &
SERVER=$!
trap 'kill $SERVER 2>/dev/null || true' EXIT
until "$BIN/tpose-server" healthcheck "127.0.0.1:$PORT" 2>/dev/null; do sleep 0.2; done
HOURS=$(ls "$DATA"/atc/atc-1024-*_train.csv | sort -t- -k3 -n)
if [ -n "$SWITCH" ]; then
  HOURS="$(echo "$HOURS" | head -n "$SWITCH") $(ls "$DATA"/eth-ucy/*/test/*.txt)"
fi
T0=$(head -1 "$(echo "$HOURS" | head -1)" | cut -d, -f1)
i=0
for f in $HOURS; do
  i=$((i + 1))
  echo "== hour $i: $(basename "$f")" >&2
  "$PY" models/atc_replay.py "127.0.0.1:$PORT" "$f" --t0 "$(python3 -c "print($T0 + 3600 * $i)")" >> "$OUT/replay.jsonl"
  sleep 2
  curl -s "127.0.0.1:$MPORT/metrics" > "$OUT/metrics/after-$i.txt"
  if [ $((i % JOB_EVERY)) -eq 0 ]; then
    echo "== the job after hour $i" >&2
    # shellcheck disable=SC2086
    "$BIN/tpose-train" adapt --log "$OUT/log" --served "$OUT/serving.onnx" --out "$OUT/adapt" \
      ${ADAPT_FLAGS:-} >> "$OUT/adapt.jsonl" 2>> "$OUT/adapt.log" || echo "adapt failed after hour $i" >&2
    echo "{\"hour\": $i, \"verdicts\": $(wc -l < "$OUT/adapt/verdicts.jsonl" 2>/dev/null || echo 0)}" >> "$OUT/jobs.jsonl"
  fi
done
sleep 3
kill $SERVER; wait $SERVER 2>/dev/null || true
if [ -n "$SWITCH" ]; then
  "$PY" models/site_loop_report.py "$OUT" "$RES" switch > "$RES/switch.md"
  cat "$RES/switch.md"
  exit 0
fi

echo "== held-out ATC persons and ETH/UCY's test scenes" >&2
ATC=(--data "$DATA/atc" --format atc --dt 0.4 --val-fraction 0.2 --part val --obs 8 --pred 12 --json)
"$BIN/tpose-train" eval "${ATC[@]}" --predictor cv --samples 0 > "$OUT/atc-cv.json"
"$BIN/tpose-train" eval "${ATC[@]}" --predictor models/default-eth-ucy.onnx --samples 20 > "$OUT/atc-before.json"
"$BIN/tpose-train" eval "${ATC[@]}" --predictor "$OUT/serving.onnx" --samples 20 > "$OUT/atc-after.json"
ETH=(--dt 0.4 --obs 8 --pred 12 --json --site eth-ucy --site-part test)
"$BIN/tpose-train" eval "${ETH[@]}" --predictor cv --samples 0 > "$OUT/eth-cv.json"
"$BIN/tpose-train" eval "${ETH[@]}" --predictor models/default-eth-ucy.onnx --samples 20 > "$OUT/eth-before.json"
"$BIN/tpose-train" eval "${ETH[@]}" --predictor "$OUT/serving.onnx" --samples 20 > "$OUT/eth-after.json"
"$PY" models/site_loop_report.py "$OUT" "$RES" > "$RES/results.md"
cat "$RES/results.md"
