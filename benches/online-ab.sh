#!/bin/bash
# The online correction on and off, alternating twice on one machine: one robot (1 stream × 20
# tracks) and 400 tracks (40 streams × 10), 2.5 Hz, K = 20, 12 steps, 12 s each (tpose-load).
# Needs `cargo build --release --bin tpose-server --bin tpose-load`.
cd "$(dirname "$0")/.."
B="${CARGO_TARGET_DIR:-target}/release"
for round in 1 2; do
for on in true false; do
  $B/tpose-server --listen 127.0.0.1:50571 --metrics-listen "" --set online.enabled=$on >/dev/null 2>&1 &
  pid=$!
  for _ in $(seq 50); do $B/tpose-server healthcheck 127.0.0.1:50571 2>/dev/null && break; sleep 0.2; done
  echo "online=$on round $round"
  $B/tpose-load --addr http://127.0.0.1:50571 --streams 1 --tracks 20 --rate 2.5 --seconds 12 --label "online=$on r$round" --json
  $B/tpose-load --addr http://127.0.0.1:50571 --streams 40 --tracks 10 --rate 2.5 --seconds 12 --label "online=$on r$round 400 tracks" --json
  kill $pid; wait $pid 2>/dev/null
done; done
