#!/usr/bin/env bash
# Soak: the real tpose-server under tpose-load for a long time (default 30 min at 200 tracks,
# 20 streams × 10 real ETH/UCY tracks at 2.5 Hz, 20 samples × 12 steps), its RSS sampled every
# 10 s; then the clients leave and the active-sessions and active-tracks gauges must fall to 0.
# Then SIGTERM: exit 0. Writes benches/soak/results/{rss.tsv,load.jsonl,summary.md}.
# Usage: benches/soak/run.sh [SECONDS] [STREAMS]     (not in CI: too long)
set -euo pipefail
cd "$(dirname "$0")/../.."
secs="${1:-1800}"
streams="${2:-20}"
out=benches/soak/results
mkdir -p "$out"
cargo build --release --locked --bins >&2
bin="${CARGO_TARGET_DIR:-target}/release"
port=50161
mport=50162
TPOSE_LOG_FORMAT=json "$bin/tpose-server" --listen "127.0.0.1:$port" --metrics-listen "127.0.0.1:$mport" > "$out/server.log" 2>&1 &
server=$!
trap 'kill $server 2>/dev/null || true' EXIT
until "$bin/tpose-server" healthcheck "127.0.0.1:$port" 2>/dev/null; do sleep 0.2; done
gauge() { curl -s "http://127.0.0.1:$mport/metrics" | awk -v k="$1" '$1 == k {print $2}'; }
echo -e "t_s\trss_kib\tsessions\ttracks" > "$out/rss.tsv"
(
  t0=$(date +%s)
  while kill -0 $server 2>/dev/null; do
    rss=$(awk '/^VmRSS/ {print $2}' /proc/$server/status)
    echo -e "$(( $(date +%s) - t0 ))\t$rss\t$(gauge tpose_active_sessions)\t$(gauge tpose_active_tracks)" >> "$out/rss.tsv"
    sleep 10
  done
) &
sampler=$!
"$bin/tpose-load" --addr "http://127.0.0.1:$port" --streams "$streams" --tracks 10 --rate 2.5 \
  --seconds "$secs" --json > "$out/load.jsonl"
sleep 12  # one more sample with the clients gone
sessions=$(gauge tpose_active_sessions); tracks=$(gauge tpose_active_tracks)
kill -TERM $server; code=0; wait $server || code=$?
kill $sampler 2>/dev/null || true
python3 benches/soak/summary.py "$out" "$sessions" "$tracks" "$code" "$secs"
