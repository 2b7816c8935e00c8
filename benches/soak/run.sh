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
"$bin/tpose-server" --listen "127.0.0.1:$port" --metrics-listen "127.0.0.1:$mport" > "$out/server.log" 2>&1 &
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
python3 - "$out" "$sessions" "$tracks" "$code" "$secs" <<'PY'
import json, sys
out, sessions, tracks, code, secs = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4]), sys.argv[5]
rows = [l.split("\t") for l in open(f"{out}/rss.tsv").read().split("\n")[1:] if l.strip()]
rss = [(int(r[0]), int(r[1])) for r in rows if r[1]]
warm = [k for t, k in rss if t >= 60] or [k for _, k in rss]
growth = 100.0 * (max(warm) - warm[0]) / warm[0]
load = [json.loads(l) for l in open(f"{out}/load.jsonl") if l.strip()]
errors = sum(int(r.get("errors", 0)) for r in load)
ok = errors == 0 and growth < 5 and sessions == "0" and tracks == "0" and code == 0
with open(f"{out}/summary.md", "w") as f:
    f.write(f"# Soak: {secs} s, `benches/soak/run.sh {secs}`\n\n")
    f.write("| measure | value | bound |\n|---|---|---|\n")
    f.write(f"| failed frames | {errors} | 0 |\n")
    f.write(f"| RSS after 60 s warm-up: first, max (KiB) | {warm[0]}, {max(warm)} | growth < 5 % |\n")
    f.write(f"| RSS growth after warm-up | {growth:.2f} % | < 5 % |\n")
    f.write(f"| active sessions, tracks after the clients left | {sessions}, {tracks} | 0, 0 |\n")
    f.write(f"| exit code after SIGTERM | {code} | 0 |\n")
    for r in load:
        f.write(f"\nload: {json.dumps(r)}\n")
    f.write(f"\n{'PASS' if ok else 'FAIL'}\n")
print(open(f"{out}/summary.md").read())
sys.exit(0 if ok else 1)
PY
