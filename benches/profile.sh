#!/usr/bin/env bash
# Where tpose-server spends its CPU under load, beside the model step alone: the server on the
# default model, tpose-load at TRACKS tracks (2.5 Hz, 10 per stream) for 12 s; over 6 s of it
# the CPU shares of server, load generator and idle (/proc) and `perf record` on the server;
# then the server's own step metrics (rows per step, wall time per row), and `perf record` on
# the step bench (one thread, nothing else running) at the server's mean rows per step. The two
# symbol tables side by side say whether tract runs slower in the server or only waits longer.
#   benches/profile.sh [TRACKS]     (default 500; needs Debian's linux-perf: `perf`)
# Reads $TPOSE_DATA (default ../shared/data). Run it on an idle machine.
set -euo pipefail
cd "$(dirname "$0")/.."
export TPOSE_DATA="${TPOSE_DATA:-$(cd .. && pwd)/shared/data}"
tracks=${1:-500}
command -v perf > /dev/null || { echo "needs perf (apt-get install linux-perf)" >&2; exit 1; }
cargo build --release --locked --bins >&2
bin="${CARGO_TARGET_DIR:-target}/release"
out=$(mktemp -d)
port=$((20000 + RANDOM % 20000))
"$bin/tpose-server" --listen "127.0.0.1:$port" --metrics-listen "127.0.0.1:$((port + 1))" \
  --model default=models/default.onnx > /dev/null 2>&1 &
server=$!
trap 'kill $server 2>/dev/null || true; rm -rf "$out"' EXIT
for _ in $(seq 100); do
  "$bin/tpose-server" healthcheck "127.0.0.1:$port" 2>/dev/null && break
  sleep 0.2
done
"$bin/tpose-load" --addr "http://127.0.0.1:$port" --levels "$tracks" --seconds 12 --json \
  > "$out/load.json" &
load=$!
ticks() { awk '{print $14 + $15}' "/proc/$1/stat"; }
machine() { awk '/^cpu /{print $2 + $3 + $4 + $5 + $6 + $7 + $8, $5}' /proc/stat; }
sleep 3
s1=$(ticks $server); l1=$(ticks $load); read -r t1 i1 < <(machine)
perf record -F 999 -g -p "$server" -o "$out/perf.data" -- sleep 6 > /dev/null 2>&1
s2=$(ticks $server); l2=$(ticks $load); read -r t2 i2 < <(machine)
wait "$load"
metric() { curl -s "127.0.0.1:$((port + 1))/metrics" | awk -v m="$1" '$1 == m {print $2}'; }
rows=$(metric tpose_batch_size_sum); steps=$(metric tpose_batch_size_count)
step_s=$(metric tpose_model_step_seconds_sum)
echo "== CPU over 6 s under load, of both cores: server $((100 * (s2 - s1) / (t2 - t1))) %," \
  "tpose-load $((100 * (l2 - l1) / (t2 - t1))) %, idle $((100 * (i2 - i1) / (t2 - t1))) %"
mean_rows=$(python3 -c "print(round($rows / $steps))")
python3 -c "print(f'== server steps: {$steps:.0f}, {$mean_rows} rows on average, {1e6 * $step_s / $rows:.2f} µs of wall time per row')"
echo "== server, top symbols by own time"
perf report -i "$out/perf.data" --no-children --sort sym --stdio -g none 2> /dev/null |
  awk '/%/ && n++ < 25'
cat "$out/load.json"
kill $server 2>/dev/null || true
echo "== step bench alone at $mean_rows rows, top symbols by own time"
step=$(cargo bench --locked --bench step --no-run 2>&1 | grep -o '[^ (]*/deps/step-[0-9a-f]*' | head -1)
TPOSE_STEP_BATCHES=$mean_rows TPOSE_STEP_SECONDS=5 perf record -F 999 -g -o "$out/step.data" -- \
  "$step" models/default.onnx 2> /dev/null | grep '"engine"'
perf report -i "$out/step.data" --no-children --sort sym --stdio -g none 2> /dev/null |
  awk '/%/ && n++ < 12'
