#!/usr/bin/env bash
# Cross-scene validation (models/README.md, "Ablations"): for each ETH/UCY fold, one training
# scene is held out of training and is the validation split (biwi_hotel; crowds_zara02 for the
# hotel fold), for two configurations: "a" (one layer, the fold settings of train.sh) and "slow".
#   models/ablation-cross-scene.sh [FOLD…]   (default: all five; models go to $OUT)
set -euo pipefail
cd "$(dirname "$0")/.."
D="${TPOSE_DATA:-../shared/data}/eth-ucy"
T="${TPOSE_TRAIN:-cargo run --release --bin tpose-train --}"
OUT="${TPOSE_ABLATION_OUT:-/tmp/tpose-ablation}"
L=models/logs/ablation/cross-scene
mkdir -p "$OUT" "$L"
[ $# -gt 0 ] || set -- eth hotel univ zara1 zara2
for f in "$@"; do
  if [ "$f" = hotel ]; then v=crowds_zara02; else v=biwi_hotel; fi
  data=()
  for x in "$D/$f"/train/*.txt; do
    case "$(basename "$x")" in "$v"*) ;; *) data+=(--data "$x") ;; esac
  done
  val=(--val "$D/$f/train/${v}_train.txt" --val "$D/$f/val/${v}_val.txt")
  $T train "${data[@]}" "${val[@]}" --variant pose --layers 1 --out "$OUT/$f-pose-l1-a.onnx" \
    --epochs 10 --epochs2 4 --stride 3 --patience 4 --seed 0 --quiet \
    > "$L/$f-pose-l1-a.json" 2> "$L/$f-pose-l1-a.log"
  $T train "${data[@]}" "${val[@]}" --variant pose --layers 1 --lr 0.0005 --lr2 0.0003 \
    --out "$OUT/$f-pose-l1-slow.onnx" --epochs 24 --epochs2 6 --stride 3 --patience 8 --seed 0 --quiet \
    > "$L/$f-pose-l1-slow.json" 2> "$L/$f-pose-l1-slow.log"
done
