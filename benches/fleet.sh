#!/usr/bin/env bash
# The fleet's shape against one client's (issue: speed in the shape of a fleet): the same 2 000
# tracks at 2.5 Hz (20 samples × 12 steps) offered as 400 clients, each with its own token and
# one stream of 5 tracks, and as one client's 20 streams × 100 tracks; tpose-load against the
# real tpose-server on the default model. SERVERS: the binaries to compare side by side
# (default: this tree's), each run in turn with both shapes, ROUNDS times alternating.
#
# Usage: benches/fleet.sh [SECONDS]  (default 20) → a markdown table on stdout
#   TRACKS: the total (default 2000; the fleet is TRACKS / 5 clients, one client TRACKS / 100 streams)
#   SETTINGS: configurations to compare, each KEY=VALUE passed as `--set` to every server in turn
#     ("-": none; default "-"), e.g. SETTINGS="huge_pages=true huge_pages=false"
set -euo pipefail
cd "$(dirname "$0")/.."
export TPOSE_DATA="${TPOSE_DATA:-../shared/data}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target}"
secs="${1:-20}"
tracks="${TRACKS:-2000}"
clients=$((tracks / 5))
streams=$((tracks / 100))
cargo build --release --locked --bin tpose-server --bin tpose-load >&2
bin="$CARGO_TARGET_DIR/release"
servers="${SERVERS:-$bin/tpose-server}"
rounds="${ROUNDS:-1}"
settings="${SETTINGS:--}"
work=$(mktemp -d)
pid=""
trap '[ -n "$pid" ] && kill "$pid" 2>/dev/null; rm -rf "$work"' EXIT
python3 benches/clients.py "$work" "$clients"
port=50591
echo "| server | shape | tracks | streams | offered frames/s | frames/s | predictions/s | p50 (ms) | p95 (ms) | p99 (ms) | errors |"
echo "|---|---|---|---|---|---|---|---|---|---|---|"
for r in $(seq "$rounds"); do
  for s in $servers; do for set in $settings; do
    extra=(); [ "$set" = - ] || extra=(--set "$set")
    "$s" --listen "127.0.0.1:$port" --metrics-listen "" --set "auth.tokens_file=$work/clients.toml" \
      --set limits.max_sessions=1024 "${extra[@]}" >/dev/null 2>&1 &
    pid=$!
    for _ in $(seq 100); do "$bin/tpose-server" healthcheck "127.0.0.1:$port" 2>/dev/null && break; sleep 0.2; done
    label="$(basename "$s")${extra:+ $set} r$r"
    "$bin/tpose-load" --addr "http://127.0.0.1:$port" --clients "$clients" --tokens-file "$work/tokens.txt" \
      --streams "$clients" --tracks 5 --rate 2.5 --seconds "$secs" --label "$label | $clients clients × 1 × 5" | tail -n 1
    "$bin/tpose-load" --addr "http://127.0.0.1:$port" --token "$(head -n 1 "$work/tokens.txt")" \
      --streams "$streams" --tracks 100 --rate 2.5 --seconds "$secs" --label "$label | 1 client × $streams × 100" | tail -n 1
    kill "$pid"; wait "$pid" 2>/dev/null || true
    pid=""
  done; done
done
