#!/usr/bin/env bash
# Cross-scene validation (models/EXPERIMENTS.md, "Ablations"): for each ETH/UCY fold, one training
# scene is held out of training and is the validation split (biwi_hotel; crowds_zara02 for the
# hotel fold); no test scene is read.
#   models/ablation-cross-scene.sh NAME [TRAIN FLAG…]
# trains one layer with the fold settings of train.sh plus the flags; logs go to
# models/logs/ablation/cross-scene/<fold>-pose-l1-NAME.{json,log}, models to $TPOSE_ABLATION_OUT.
# $FOLDS picks folds (default: all five). Configurations measured (the README's table):
#   a                                     (the fold settings)
#   slow  --lr 0.0005 --lr2 0.0003 --epochs 24 --epochs2 6 --patience 8
#   heading  --position-mode heading
#   roll12y-rotate-w30-{mirror,reverse,speed30,mrs}  shipped flags + --mirror / --reverse /
#     --speed-jitter 0.3 / all three
#   roll12y-rotate-w30-noise{05,10,20}[h]  shipped flags + --position-noise 0.05 / 0.1 / 0.2
set -euo pipefail
cd "$(dirname "$0")/.."
name=${1:?usage: $0 NAME [TRAIN FLAG…]}; shift
D="${TPOSE_DATA:-../shared/data}/eth-ucy"
T="${TPOSE_TRAIN:-cargo run --release --bin tpose-train --}"
OUT="${TPOSE_ABLATION_OUT:-/tmp/tpose-ablation}"
L=models/logs/ablation/cross-scene
mkdir -p "$OUT" "$L"
for f in ${FOLDS:-eth hotel univ zara1 zara2}; do
  if [ "$f" = hotel ]; then v=crowds_zara02; else v=biwi_hotel; fi
  data=()
  for x in "$D/$f"/train/*.txt; do
    case "$(basename "$x")" in "$v"*) ;; *) data+=(--data "$x") ;; esac
  done
  val=(--val "$D/$f/train/${v}_train.txt" --val "$D/$f/val/${v}_val.txt")
  # Later flags win, so the configuration's flags follow the fold settings.
  $T train "${data[@]}" "${val[@]}" --variant pose --layers 1 --out "$OUT/$f-pose-l1-$name.onnx" \
    --epochs 10 --epochs2 4 --stride 3 --patience 4 --seed 0 --quiet "$@" \
    > "$L/$f-pose-l1-$name.json" 2> "$L/$f-pose-l1-$name.log"
done
# One line per fold: validation ADE / FDE and constant velocity's ADE on the same windows.
for f in ${FOLDS:-eth hotel univ zara1 zara2}; do
  python3 - "$L/$f-pose-l1-$name" <<'PY'
import json, re, sys
j = json.load(open(sys.argv[1] + ".json"))["validation"]
cv = re.search(r"constant velocity on the validation windows: ADE ([0-9.]+)", open(sys.argv[1] + ".log").read())
print(f"{sys.argv[1]}: ADE {j['ade']:.3f} FDE {j['fde']:.3f} CV {cv.group(1) if cv else '?'} cov {j['coverage_1sigma']:.3f}/{j['coverage_2sigma']:.3f}")
PY
done
