#!/usr/bin/env bash
# Where tpose-server spends its CPU under load: the server on the default model, tpose-load at
# TRACKS tracks (2.5 Hz, 10 per stream) for 10 s, `perf record` on the server for 6 s of it, then
# the top symbols by own time and the load's result line.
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
"$bin/tpose-load" --addr "http://127.0.0.1:$port" --levels "$tracks" --seconds 10 --json \
  > "$out/load.json" &
load=$!
sleep 2
perf record -F 999 -g -p "$server" -o "$out/perf.data" -- sleep 6 > /dev/null 2>&1
wait "$load"
perf report -i "$out/perf.data" --no-children --sort sym --stdio -g none 2> /dev/null |
  awk '/%/ && n++ < 25'
cat "$out/load.json"
