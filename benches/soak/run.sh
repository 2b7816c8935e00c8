#!/usr/bin/env bash
# Soak and faults, the real tpose-server under tpose-load (not in CI: too long):
# 1. soak: SECONDS (default 30 min) at 200 tracks, 20 streams × 10 real ETH/UCY tracks at 2.5 Hz,
#    20 samples × 12 steps, RSS sampled every 10 s; then the clients leave and the active-sessions
#    and active-tracks gauges must fall to 0;
# 2. SIGKILL mid-load: the server killed 20 s into 60 s of reconnecting load and started again on
#    the same port; every stream must reconnect and re-warm, no track answered WARMING_UP after
#    its re-warm;
# 3. SIGTERM mid-load: exit 0 within shutdown_grace_s (+1 s), the frames in flight answered or
#    cancelled.
# Writes benches/soak/results/{rss.tsv,load.jsonl,kill.jsonl,term.jsonl,faults.env,summary.md}.
# Usage: benches/soak/run.sh [SECONDS] [STREAMS]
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
grace=5
server=
start_server() {
  TPOSE_LOG_FORMAT=json "$bin/tpose-server" --listen "127.0.0.1:$port" --metrics-listen "127.0.0.1:$mport" \
    --set shutdown_grace_s=$grace >> "$out/server.log" 2>&1 &
  server=$!
  until "$bin/tpose-server" healthcheck "127.0.0.1:$port" 2>/dev/null; do sleep 0.1; done
}
load() { "$bin/tpose-load" --addr "http://127.0.0.1:$port" --streams "$streams" --tracks 10 --rate 2.5 --json "$@"; }
gauge() { curl -s "http://127.0.0.1:$mport/metrics" | awk -v k="$1" '$1 == k {print $2}'; }
: > "$out/server.log"
trap 'kill $server 2>/dev/null || true' EXIT

echo "== 1. soak, $secs s" >&2
start_server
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
load --seconds "$secs" > "$out/load.jsonl"
sleep 12  # one more sample with the clients gone
sessions=$(gauge tpose_active_sessions); tracks=$(gauge tpose_active_tracks)
kill $sampler 2>/dev/null || true

echo "== 2. SIGKILL 20 s into 60 s of reconnecting load, then a restart" >&2
load --seconds 60 --reconnect > "$out/kill.jsonl" &
loader=$!
sleep 20
kill -KILL $server; wait $server 2>/dev/null || true
t_kill=$(date +%s.%N)
start_server
restart_s=$(echo "$(date +%s.%N) - $t_kill" | bc)
wait $loader || true

echo "== 3. SIGTERM 10 s into the load" >&2
load --seconds 30 > "$out/term.jsonl" &
loader=$!
sleep 10
t_term=$(date +%s.%N)
kill -TERM $server; code=0; wait $server || code=$?
exit_s=$(echo "$(date +%s.%N) - $t_term" | bc)
wait $loader || true
cancelled=$(grep -c '"grace period over' "$out/server.log" || true)
cat > "$out/faults.env" <<ENV
restart_s=$restart_s
term_exit_code=$code
term_exit_s=$exit_s
grace_s=$grace
grace_overrun_lines=$cancelled
ENV
python3 benches/soak/summary.py "$out" "$sessions" "$tracks" "$secs"
