#!/usr/bin/env bash
# How far the online correction's shares sit from their targets on the VALIDATION parts, over
# sampling seeds: `tpose-train eval --online --site-part val` for the five runs of
# models/online.sh (each site's leave-one-out model of models/cross-site.sh; the default on
# ATC and L-CAS) × SEEDS seeds, two at a time. Per run and overall: the rms deviation (points)
# of 1σ and 2σ, pooled and at steps 3 / 5 / 12, from 39.3 % / 86.5 %, the worst, and how many
# readings are beyond ±3 points. Compares a change of the procedure without touching test data.
#
# Usage: models/online-seeds.sh [CROSS_SITE_OUT] [-- --online-set KEY=VALUE ...]
#   (default target/cross-site; SEEDS=4)
set -euo pipefail
cd "$(dirname "$0")/.."
export TPOSE_DATA="${TPOSE_DATA:-../shared/data}"
LOO=target/cross-site
if [ $# -gt 0 ] && [ "$1" != "--" ]; then LOO=$1; shift; fi
[ "${1:-}" = "--" ] && shift
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target}"
cargo build --release --locked --bin tpose-train
B="$CARGO_TARGET_DIR/release"
OUT=$(mktemp -d)
trap 'rm -rf "$OUT"' EXIT
for seed in $(seq 1 "${SEEDS:-4}"); do
  for run in eth-ucy:loo atc:loo lcas:loo atc:default lcas:default; do
    site=${run%%:*} model=${run##*:}
    p="$LOO/loo-$site-files-long.onnx"
    [ "$model" = default ] && p=models/default.onnx
    "$B/tpose-train" eval --online --json --site "$site" --site-part val --predictor "$p" \
      --seed "$seed" "$@" 2>/dev/null > "$OUT/$site-$model-$seed.json" &
    while [ "$(jobs -r | wc -l)" -ge 2 ]; do sleep 0.5; done
  done
done
wait
python3 - "$OUT" <<'PY'
import collections, glob, json, os, sys
by = collections.defaultdict(list)
for f in sorted(glob.glob(sys.argv[1] + "/*.json")):
    d = json.load(open(f))
    steps = {s["step"]: s for s in d["steps"]}
    run = os.path.basename(f).rsplit("-", 1)[0]
    for key, target in (("inside_1sigma", 39.3), ("inside_2sigma", 86.5)):
        for v in [d["pooled"][key]] + [steps[i][key] for i in (3, 5, 12)]:
            by[run].append(100 * v - target)
def row(name, v):
    rms = (sum(x * x for x in v) / len(v)) ** 0.5
    beyond = sum(abs(x) > 3 for x in v)
    print(f"| {name} | {rms:.2f} | {max(map(abs, v)):.1f} | {beyond} / {len(v)} |")
print("| val run | rms deviation (points) | worst | beyond ±3 |\n|---|---|---|---|")
for run, v in sorted(by.items()):
    row(run, v)
row("all", [x for v in by.values() for x in v])
PY
