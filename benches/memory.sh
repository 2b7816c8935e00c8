#!/usr/bin/env bash
# What an idle track costs in RSS, and what the allocator's purge delay trades for it: the real
# tpose-server (default model, no config) under tpose-load, for each MIMALLOC_PURGE_DELAY (ms;
# "default" is mimalloc's own), ROUNDS times alternating:
#   memory: after a warm-up of 2 streams × 1000 tracks, the RSS with none held, with 2 000 and
#     with 10 000 idle tracks (streams of 1000, held open after 2 s of frames);
#   speed: one robot's frame (1 stream × 20 tracks, 20 samples × 12 steps, 10 Hz) and 1 500
#     tracks at 2.5 Hz (150 streams × 10), each for 8 s: p50 / p99 of the frame.
#
# Usage: benches/memory.sh  → a markdown table on stdout
set -euo pipefail
cd "$(dirname "$0")/.."
export TPOSE_DATA="${TPOSE_DATA:-../shared/data}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target}"
cargo build --release --locked --bin tpose-server --bin tpose-load >&2
bin="$CARGO_TARGET_DIR/release"
rounds="${ROUNDS:-2}"
delays="${DELAYS:-default 10 0}"
port=50593
pid=""
trap '[ -n "$pid" ] && kill "$pid" 2>/dev/null' EXIT
rss() { awk '/^VmRSS/ {print $2}' "/proc/$pid/status"; }
load() { "$bin/tpose-load" --addr "http://127.0.0.1:$port" --json "$@"; }
hold() { # streams of 1000 idle tracks → RSS (kB) while they are held
  load --streams "$1" --tracks 1000 --rate 0 --seconds 2 --samples 1 --horizon 1 --hold 6 > /dev/null &
  local l=$!
  sleep 6
  rss
  wait "$l"
}
ms() { python3 -c 'import json,sys; d=json.loads(sys.stdin.read()); print("%.1f / %.1f" % (d["p50_ms"], d["p99_ms"]))'; }
echo "| purge delay (ms) | round | RSS empty (MiB) | 2 000 idle (MiB) | 10 000 idle (MiB) | per track, literal (KiB) | robot frame p50 / p99 (ms) | 1 500 tracks p50 / p99 (ms) |"
echo "|---|---|---|---|---|---|---|---|"
for r in $(seq "$rounds"); do
  for d in $delays; do
    env_delay=()
    [ "$d" != default ] && env_delay=(MIMALLOC_PURGE_DELAY="$d")
    env "${env_delay[@]}" "$bin/tpose-server" --listen "127.0.0.1:$port" --metrics-listen "" \
      >/dev/null 2>&1 &
    pid=$!
    for _ in $(seq 100); do "$bin/tpose-server" healthcheck "127.0.0.1:$port" 2>/dev/null && break; sleep 0.2; done
    hold 2 > /dev/null
    sleep 1
    empty=$(rss); two=$(hold 2); sleep 1; ten=$(hold 10)
    robot=$(load --streams 1 --tracks 20 --rate 10 --seconds 8 | ms)
    fleet=$(load --streams 150 --tracks 10 --rate 2.5 --seconds 8 | ms)
    kill "$pid"; wait "$pid" 2>/dev/null || true; pid=""
    python3 -c "
e, t2, t10 = $empty, $two, $ten
print(f'| $d | $r | {e/1024:.1f} | {t2/1024:.1f} | {t10/1024:.1f} | {(t10-e)/10000:.2f} | $robot | $fleet |')"
  done
done
