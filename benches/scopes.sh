#!/usr/bin/env bash
# What the online correction's state costs per scope (issue: speed in the shape of a fleet,
# memory), counted as an idle track is (benches/memory.sh): the RSS the real tpose-server
# (default model, online correction on as by default) literally grows by when N more clients,
# each with its own token and so its own scope, have streamed and left. Each client streams 5
# tracks at 0.5 frames/s for SECS seconds (its outcomes learnt as the truth arrives); the RSS
# is read once their tracks have expired (track_ttl_s = 3), after a warm-up fleet of W clients
# did the same (what the first frames allocate once). The scopes held are the server's gauge.
#
# Usage: benches/scopes.sh  → a markdown table on stdout
#   N (default 500), W (default 100), SECS (default 12), ROUNDS (default 2)
set -euo pipefail
cd "$(dirname "$0")/.."
export TPOSE_DATA="${TPOSE_DATA:-../shared/data}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target}"
cargo build --release --locked --bin tpose-server --bin tpose-load >&2
bin="$CARGO_TARGET_DIR/release"
n="${N:-500}"; w="${W:-100}"; secs="${SECS:-12}"; rounds="${ROUNDS:-2}"
work=$(mktemp -d)
pid=""
trap '[ -n "$pid" ] && kill "$pid" 2>/dev/null; rm -rf "$work"' EXIT
python3 benches/clients.py "$work" $((w + n))
head -n "$w" "$work/tokens.txt" > "$work/warm.txt"
tail -n +$((w + 1)) "$work/tokens.txt" > "$work/more.txt"
port=50595; mport=50596
rss() { awk '/^VmRSS/ {print $2}' "/proc/$pid/status"; }
scopes() { curl -s "127.0.0.1:$mport/metrics" | awk '$1 == "tpose_online_scopes" {print $2}'; }
fleet() { # streams of 5 tracks, one per client of token file $1, then a wait past their tracks' TTL
  "$bin/tpose-load" --addr "http://127.0.0.1:$port" --clients "$2" --tokens-file "$1" --streams "$2" \
    --tracks 5 --rate 0.5 --seconds "$secs" --json > /dev/null
  sleep 6
}
echo "| round | RSS after the warm-up (MiB) | scopes | RSS with $n more clients (MiB) | scopes | per scope, literal (KiB) |"
echo "|---|---|---|---|---|---|"
for r in $(seq "$rounds"); do
  "$bin/tpose-server" --listen "127.0.0.1:$port" --metrics-listen "127.0.0.1:$mport" \
    --set "auth.tokens_file=$work/clients.toml" --set limits.max_sessions=1024 \
    --set track_ttl_s=3 >/dev/null 2>&1 &
  pid=$!
  for _ in $(seq 100); do "$bin/tpose-server" healthcheck "127.0.0.1:$port" 2>/dev/null && break; sleep 0.2; done
  fleet "$work/warm.txt" "$w"
  a=$(rss); sa=$(scopes)
  fleet "$work/more.txt" "$n"
  b=$(rss); sb=$(scopes)
  kill "$pid"; wait "$pid" 2>/dev/null || true; pid=""
  python3 -c "
a, b, sa, sb = $a, $b, $sa, $sb
print(f'| $r | {a/1024:.1f} | {sa:.0f} | {b/1024:.1f} | {sb:.0f} | {(b-a)/max(sb-sa,1):.2f} |')"
done
