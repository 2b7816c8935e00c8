#!/usr/bin/env bash
# Leave one data set out: for each of ETH/UCY, ATC and L-CAS, models trained on the other two
# (training parts only) are scored on the held-out set, every set through the same loaders at
# 0.4 s, 8 → 12 (the sites and their train / val / test parts: tpose_core::data::site).
#
#  1. Choice: each configuration below trains three leave-one-out models; each is scored on its
#     held-out set's val part (never its test part). The configuration with the best mean ratio
#     of ADE to the better of constant velocity and the gated baseline wins.
#  2. With it: the generalist (all three training parts) and the own models of ATC and L-CAS
#     (ETH/UCY's own models are the shipped fold models). The generalist and the ETH/UCY-only
#     default (models/default-eth-ucy.onnx, the default until the generalist replaced it) are
#     both scored on the three val parts: the generalist replaces the default only if it is
#     better there (done by hand, with its card).
#  3. Test: every predictor on every held-out set's test part; and ETH/UCY's test scenes as a
#     1 Hz tracker would see them (--coarsen 1), to measure what ATC's 1 Hz does to a 0.4 s model.
#
# Usage: models/cross-site.sh [OUT]   (default target/cross-site; results in models/cross-site/)
# Outputs already in OUT are kept, so a stopped run goes on where it stopped.
set -euo pipefail
cd "$(dirname "$0")/.."
export TPOSE_DATA="${TPOSE_DATA:-../shared/data}"
OUT="${1:-target/cross-site}"
RES=models/cross-site
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target}"
cargo build --release --locked --bin tpose-train
T="$CARGO_TARGET_DIR/release/tpose-train"
mkdir -p "$OUT" "$RES"
SITES=(eth-ucy atc lcas)

# default-eth-ucy's recipe (models/train.sh), at one step for every site; an epoch is 16384 slices
# (default-eth-ucy's is about 14500) drawn from the sites' files, since ATC's day has 30 times the
# slices of the others together.
RECIPE=(--dt 0.4 --variant pose --layers 1 --hidden 64 --rollout-steps 12 --rollout-weight 30
  --rotate --base-window 6 --base-gate -0.05 --weight-average 0.98 --epochs 14 --epochs2 6
  --patience 5 --stride 2 --seed 0 --quiet)
CONFIGS=(files sqrt files-long files-noise)
config() {
  case "$1" in
    files) echo --scene-balance 0 --epoch-slices 16384 ;;       # every file alike
    sqrt) echo --scene-balance 0.5 --epoch-slices 16384 ;;      # files ∝ √slices
    files-long) echo --scene-balance 0 --epoch-slices 32768 ;;  # twice the slices an epoch
    files-noise) echo --scene-balance 0 --epoch-slices 16384 --speed-jitter 0.2 --position-noise 0.03 ;;
  esac
}
others() { local s; for s in "${SITES[@]}"; do [ "$s" = "$1" ] || printf -- '--site %s ' "$s"; done; }
train() { # name, flags…
  local name=$1; shift
  [ -f "$OUT/$name.onnx" ] && return
  echo "== train $name" >&2
  "$T" train "${RECIPE[@]}" "$@" --out "$OUT/$name.tmp.onnx" > "$OUT/$name.json" 2> "$OUT/$name.log"
  mv "$OUT/$name.tmp.onnx" "$OUT/$name.onnx"
}
ev() { # name, site, part, predictor, samples, flags…
  local name=$1 site=$2 part=$3 p=$4 k=$5; shift 5
  [ -s "$OUT/$name.json" ] && return
  echo "== eval $name" >&2
  "$T" eval --dt 0.4 --obs 8 --pred 12 --json --site "$site" --site-part "$part" \
    --predictor "$p" --samples "$k" "$@" > "$OUT/$name.tmp.json"
  mv "$OUT/$name.tmp.json" "$OUT/$name.json"
}

# 1. the configuration, chosen on the held-out sets' val parts
for s in "${SITES[@]}"; do
  ev "val-$s-cv" "$s" val cv 0
  ev "val-$s-gated" "$s" val cv6@-0.05 0
  ev "val-$s-default" "$s" val models/default-eth-ucy.onnx 20
done
for c in "${CONFIGS[@]}"; do
  for s in "${SITES[@]}"; do
    # shellcheck disable=SC2046
    train "loo-$s-$c" $(others "$s") $(config "$c")
    ev "val-$s-loo-$c" "$s" val "$OUT/loo-$s-$c.onnx" 20
  done
done
CHOSEN=$(python3 models/cross_site_report.py choose "$OUT" "${CONFIGS[@]}")
echo "chosen: $CHOSEN" >&2

# 2. the generalist and the own models, with the chosen configuration
# shellcheck disable=SC2046
train generalist --site eth-ucy --site atc --site lcas $(config "$CHOSEN")
for s in atc lcas; do
  # shellcheck disable=SC2046
  train "own-$s" --site "$s" $(config "$CHOSEN")
done
for s in "${SITES[@]}"; do ev "val-$s-generalist" "$s" val "$OUT/generalist.onnx" 20; done

# 3. test parts
for s in "${SITES[@]}"; do
  ev "test-$s-cv" "$s" test cv 0
  ev "test-$s-gated" "$s" test cv6@-0.05 0
  ev "test-$s-default" "$s" test models/default-eth-ucy.onnx 20
  ev "test-$s-loo" "$s" test "$OUT/loo-$s-$CHOSEN.onnx" 20
  ev "test-$s-generalist" "$s" test "$OUT/generalist.onnx" 20
done
ev test-eth-ucy-own eth-ucy test 'models/eth-ucy/{fold}-pose.onnx' 20
for s in atc lcas; do ev "test-$s-own" "$s" test "$OUT/own-$s.onnx" 20; done
# ETH/UCY as a 1 Hz tracker sees it: resampled to 1 s, then interpolated onto 0.4 s
ev coarse-eth-ucy-cv eth-ucy test cv 0 --coarsen 1
ev coarse-eth-ucy-gated eth-ucy test cv6@-0.05 0 --coarsen 1
ev coarse-eth-ucy-loo eth-ucy test "$OUT/loo-eth-ucy-$CHOSEN.onnx" 20 --coarsen 1
ev coarse-eth-ucy-own eth-ucy test 'models/eth-ucy/{fold}-pose.onnx' 20 --coarsen 1

python3 models/cross_site_report.py report "$OUT" "$RES" "$CHOSEN" "${CONFIGS[@]}"
echo "results: $RES/results.md" >&2
