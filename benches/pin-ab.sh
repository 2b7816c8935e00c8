#!/bin/bash
# The inference threads pinned (the default, `pin_threads`) and floating, alternating three
# times on one machine: one robot (1 stream × 20 tracks, K = 20, 12 steps) back to back, at
# 2.5 Hz and at 10 Hz, 8 s each (tpose-load), then 600 tracks (60 streams × 10) at 2.5 Hz.
# Prints the rows and a table of the medians of the rounds → benches/results/pin-ab.md.
# Needs `cargo build --release --bin tpose-server --bin tpose-load`.
set -euo pipefail
cd "$(dirname "$0")/.."
export TPOSE_DATA="${TPOSE_DATA:-../shared/data}"
B="${CARGO_TARGET_DIR:-target}/release"
raw=$(mktemp)
for round in 1 2 3; do
  for pin in true false; do
    $B/tpose-server --listen 127.0.0.1:50572 --metrics-listen "" --set pin_threads=$pin >/dev/null 2>&1 &
    pid=$!
    for _ in $(seq 50); do $B/tpose-server healthcheck 127.0.0.1:50572 2>/dev/null && break; sleep 0.2; done
    for rate in 0 2.5 10; do
      r=$($B/tpose-load --addr http://127.0.0.1:50572 --streams 1 --tracks 20 --rate $rate --seconds 8 --json)
      at="at $rate Hz"; [ "$rate" = 0 ] && at="back to back"
      echo "pin_threads=$pin|robot $at|$r" | tee -a "$raw"
    done
    r=$($B/tpose-load --addr http://127.0.0.1:50572 --streams 60 --tracks 10 --rate 2.5 --seconds 8 --json)
    echo "pin_threads=$pin|600 tracks at 2.5 Hz|$r" | tee -a "$raw"
    kill $pid
    wait $pid 2>/dev/null || true
  done
done
python3 - "$raw" > benches/results/pin-ab.md <<'PY'
import json, statistics, subprocess, sys
rows = []
for l in open(sys.argv[1]):
    pin, load, js = l.strip().split("|", 2)
    rows.append(dict(json.loads(js), label=f"{pin}|{load}"))
cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
print(f"`benches/pin-ab.sh` on {cpu}, {len(open('/proc/cpuinfo').read().split('processor')) - 1} CPUs, at {commit}: "
      "the server with `pin_threads` on (the default) and off, alternating, 3 rounds of 8 s per row; "
      "medians of the rounds' p50 / p99 (ms).\n")
print("| load | pinned p50 / p99 | floating p50 / p99 | pinned ÷ floating (p50) | errors |")
print("|---|---|---|---|---|")
loads = []
for r in rows:
    load = r["label"].split("|")[1]
    if load not in loads:
        loads.append(load)
for load in loads:
    def med(pin, key):
        return statistics.median(r[key] for r in rows if r["label"] == f"pin_threads={pin}|{load}")
    errs = sum(r["stream_errors"] + r["track_errors"] for r in rows if r["label"].endswith("|" + load))
    print(f"| {load} | {med('true','p50_ms'):.1f} / {med('true','p99_ms'):.1f} | "
          f"{med('false','p50_ms'):.1f} / {med('false','p99_ms'):.1f} | "
          f"{med('true','p50_ms') / med('false','p50_ms'):.2f} | {errs} |")
PY
cat benches/results/pin-ab.md
