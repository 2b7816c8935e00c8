#!/usr/bin/env bash
# Every benchmark in one run, side by side, then the results table:
#   benches/run.sh            → benches/results/README.md (+ raw JSON lines in benches/results/raw/)
# 1. the model step: tract (benches/step/main.rs) and onnxruntime (benches/peer/ort_bench.py), one
#    thread each, batch 1/20/256/1024, three models; FLOP/s against this CPU's fp32 peak; three
#    alternating rounds of each engine alone, then pairs of short blocks taking turns on one core;
# 2. tpose-server and the Python peer (benches/peer/server.py) on the default model, checked to
#    predict alike; one track back to back; tracks at 2.5 Hz (10 per stream) until p99 ≥ 100 ms,
#    the two servers taking turns at each level;
# 3. memory: server RSS with 10 000 idle tracks minus without (and minus with 2 000).
# Reads $TPOSE_DATA (default ../shared/data). Takes about 10-15 minutes; run it on an idle machine.
set -euo pipefail
cd "$(dirname "$0")/.."
export TPOSE_DATA="${TPOSE_DATA:-$(cd .. && pwd)/shared/data}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$PWD/target}"
raw=benches/results/raw
mkdir -p "$raw"
# The tree as it is before this run rewrites its own results (tracked files under raw/).
commit="$(git rev-parse --short HEAD)$(git diff --quiet HEAD -- . ':!benches/results' || echo ' (modified)')"
step() { echo "== $*" >&2; }

step "build"
cargo build --release --locked --bins >&2
cargo bench --locked --bench step --no-run >&2
py="$(tests/py/venv.sh)"
bin="$CARGO_TARGET_DIR/release"
port() { "$py" -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])'; }
rss_kb() { awk '/^VmRSS/ {print $2}' "/proc/$1/status"; }
pids=()
trap 'for p in "${pids[@]}"; do kill "$p" 2>/dev/null || true; done' EXIT

step "model step: tract, then onnxruntime (one thread each)"
# The default (64 units), the same at the paper's 128 units, and the paper's three shared layers.
models=(models/default.onnx models/default-h128.onnx models/default-l3.onnx)
# Three rounds, alternating, so that both see the same moods of this machine; the table takes
# each engine's best median.
: > "$raw/step-tract.jsonl"; : > "$raw/step-ort.jsonl"
# With them, a check of the derived peak: numpy's SGEMM on one thread (the table takes its best).
: > "$raw/gemm.jsonl"
for _ in 1 2 3; do
  cargo bench --locked --bench step -- "${models[@]}" >> "$raw/step-tract.jsonl"
  "$py" benches/peer/ort_bench.py "${models[@]}" >> "$raw/step-ort.jsonl"
  OPENBLAS_NUM_THREADS=1 OMP_NUM_THREADS=1 "$py" benches/peer/gemm_check.py >> "$raw/gemm.jsonl"
done

step "model step, paired: tract and onnxruntime taking turns in 50 ms blocks on one core"
# The ratio within each pair is what the table reports first: the rounds above are minutes
# apart, and this machine's speed can swing by 1.5x within seconds.
pin=(); command -v taskset > /dev/null && pin=(taskset -c "$(( $(nproc) - 1 ))")
TPOSE_STEP_PAIRED="$py benches/peer/ort_bench.py --serve" "${pin[@]}" \
  cargo bench --locked --bench step -- "${models[@]}" > "$raw/step-paired.jsonl"

step "servers: tpose-server and the Python peer on models/default.onnx"
pt=$(port); pp=$(port); pm=$(port)
"$bin/tpose-server" --listen "127.0.0.1:$pt" --metrics-listen "127.0.0.1:$pm" \
  --model default=models/default.onnx --set log_format=json 2>/dev/null &
pids+=($!); tpose_pid=$!
"$py" benches/peer/server.py models/default.onnx "127.0.0.1:$pp" > "$raw/peer.log" 2>&1 &
pids+=($!); peer_pid=$!
for _ in $(seq 100); do
  "$bin/tpose-server" healthcheck "127.0.0.1:$pt" 2>/dev/null && grep -q ready "$raw/peer.log" && break
  sleep 0.2
done
"$py" benches/peer/parity.py "127.0.0.1:$pt" "127.0.0.1:$pp" \
  "$TPOSE_DATA/eth-ucy/zara1/test/crowds_zara01.txt" > "$raw/parity.txt"
cat "$raw/parity.txt" >&2

step "one track, back to back (20 samples × 12 steps)"
for s in tpose:$pt peer:$pp; do
  "$bin/tpose-load" --addr "http://127.0.0.1:${s#*:}" --streams 1 --tracks 1 --rate 0 --seconds 5 \
    --json > "$raw/one-${s%%:*}.jsonl"
done

step "tracks at 2.5 Hz, 10 per stream, 10 s per level, until p99 ≥ 100 ms (servers alternating)"
# The two servers take turns at each level, so that both see the same moods of this machine (its
# speed drifts by up to 2× within an hour); a level that misses is tried once more, for either.
passes() { "$py" -c 'import json,sys; r=json.loads(sys.stdin.read())
sys.exit(0 if r["p99_ms"] < 100 and r["stream_errors"] + r["track_errors"] == 0
         and r["frames_per_s"] >= 0.95 * r["offered_frames_per_s"] else 1)'; }
: > "$raw/load-tpose.jsonl"; : > "$raw/load-peer.jsonl"
alive=(tpose:$pt peer:$pp)
for level in 50 100 150 200 250 300 350 400 450 500 550 600 650 700 750 800 900 1000 1100 1200 1300 1400 1500 1600 1700 1800 1900 2000 2200 2400 2800 3200; do
  next=()
  for s in "${alive[@]}"; do
    for try in 1 2; do
      r=$("$bin/tpose-load" --addr "http://127.0.0.1:${s#*:}" --levels "$level" --seconds 10 --json)
      if passes <<< "$r" || [ "$try" = 2 ]; then break; fi
    done
    echo "$r" >> "$raw/load-${s%%:*}.jsonl"
    if passes <<< "$r"; then next+=("$s"); fi
  done
  [ "${#next[@]}" -gt 0 ] || break
  alive=("${next[@]}")
done

step "memory: RSS with 10 000 idle tracks minus with none, and minus with 2 000 (same frames)"
hold() { # pid, addr, streams → RSS (kB) while streams × 1000 idle tracks are held
  "$bin/tpose-load" --addr "$2" --streams "$3" --tracks 1000 --rate 0 --seconds 2 --samples 1 \
    --horizon 1 --hold 6 --json > /dev/null &
  local load=$!
  sleep 6
  rss_kb "$1"
  wait "$load"
}
mem() { # name, pid, addr
  sleep 1
  local empty two ten gauge=""
  empty=$(rss_kb "$2")
  two=$(hold "$2" "$3" 2)
  sleep 1
  ten=$(hold "$2" "$3" 10 &
        sleep 5; [ "$1" = tpose ] && curl -s "127.0.0.1:$pm/metrics" | awk '/^tpose_active_tracks / {print $2}' > "$raw/gauge.txt"; wait)
  [ "$1" = tpose ] && gauge=$(cat "$raw/gauge.txt")
  echo "{\"server\":\"$1\",\"rss_empty_kb\":$empty,\"rss_2000_kb\":$two,\"rss_10000_kb\":$ten,\"gauge\":\"$gauge\"}"
}
mem tpose "$tpose_pid" "http://127.0.0.1:$pt" > "$raw/mem.jsonl"
mem peer "$peer_pid" "http://127.0.0.1:$pp" >> "$raw/mem.jsonl"

step "table"
{
  echo "machine: $(lscpu | sed -n 's/^Model name: *//p'), $(nproc) cores, $(free -g | awk '/^Mem/ {print $2}') GiB; $(date -u +%Y-%m-%d)"
  echo "commit: $commit"
} > "$raw/machine.txt"
"$py" benches/report.py "$raw" > benches/results/README.md
cat benches/results/README.md
