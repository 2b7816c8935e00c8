#!/usr/bin/env bash
# Trains the shipped models, one command each (the model cards quote them). Usage:
#   models/train.sh default | default-eth-ucy | default-l3 | eth-ucy-pose | eth-ucy-2d | lcas | atc |
#                   ablation | calibrate | all
# Reads $TPOSE_DATA (default ../shared/data); writes models/; logs to models/logs/.
set -euo pipefail
cd "$(dirname "$0")/.."
D="${TPOSE_DATA:-../shared/data}"
T="${TPOSE_TRAIN:-cargo run --release --bin tpose-train --}"
mkdir -p models/logs models/eth-ucy

run() { # name, args...
  local name=$1; shift
  echo "== $name: tpose-train train $*" >&2
  $T train "$@" --quiet > "models/logs/$name.json" 2> "models/logs/$name.log"
}

# Every ETH/UCY scene's training part: the eth fold's train/ has all but biwi_eth's.
# default: one layer (a third of the compute, no worse on validation); default-l3: the paper's
# triple-layer shared cell.
general() { # name, layers, extra flags…
  local name=$1 layers=$2; shift 2
  run "$name" --data "$D/eth-ucy/eth/train" --data "$D/eth-ucy/hotel/train/biwi_eth_train.txt" \
    --val "$D/eth-ucy/eth/val" --val "$D/eth-ucy/hotel/val/biwi_eth_val.txt" \
    --variant pose --layers "$layers" --out "models/$name.onnx" --epochs 14 --epochs2 6 --stride 2 --patience 5 --seed 0 "$@"
}

# default, lcas and the ETH/UCY folds: one layer, rollout training and random rotations (chosen
# by cross-scene validation, models/EXPERIMENTS.md "Ablations"); default-l3 the same with three shared
# layers; atc-2d: teacher forcing only, as in the paper. ETH/UCY models (default and folds) also
# smooth jittery histories: base window 6 behind the jitter gate -0.05 (cross-scene validation).
ROLLOUT=(--rollout-steps 12 --rollout-weight 30 --rotate)
GATE=(--base-window 6 --base-gate -0.05)
# …and validate and export a moving average of the weights (over about 50 batches; cross-scene
# validation 0.265 → 0.262 m).
AVERAGE=(--weight-average 0.98)
# …with 64 hidden units, not the paper's 128: as accurate on the cross-scene validation (128 / 64
# / 32 units: 0.2619 / 0.2616 / 0.2616 m; 128 with seeds 1, 2: 0.2617, 0.2614) at about a third
# of tract's step time.
SIZE=(--hidden 64)
fold() { # fold, variant
  local extra=("${ROLLOUT[@]}" "${GATE[@]}" "${AVERAGE[@]}" "${SIZE[@]}")
  run "eth-ucy-$1-$2" --data "$D/eth-ucy/$1/train" --val "$D/eth-ucy/$1/val" --variant "$2" --layers 1 \
    --out "models/eth-ucy/$1-$2.onnx" --epochs 10 --epochs2 4 --stride 3 --patience 4 --seed 0 "${extra[@]}"
}

default_eth_ucy() { general default-eth-ucy 1 "${ROLLOUT[@]}" "${GATE[@]}" "${AVERAGE[@]}" "${SIZE[@]}"; }
# The default: the generalist of models/cross-site.sh (its configuration chosen there, on the
# leave-one-data-set-out validation): default-eth-ucy's recipe on the training parts of all three
# sites at one step, every file alike, 32768 slices an epoch (tpose_core::data::site).
default() {
  run default --site eth-ucy --site atc --site lcas --dt 0.4 --variant pose --layers 1 \
    --out models/default.onnx --epochs 14 --epochs2 6 --stride 2 --patience 5 --seed 0 \
    --scene-balance 0 --epoch-slices 32768 "${ROLLOUT[@]}" "${GATE[@]}" "${AVERAGE[@]}" "${SIZE[@]}"
}
default_l3() { general default-l3 3 "${ROLLOUT[@]}" "${GATE[@]}" "${AVERAGE[@]}"; }

eth_ucy() { for f in ${FOLDS:-eth hotel univ zara1 zara2}; do fold "$f" "$1"; done; }

# Ablations chosen on the validation splits (logs only; the models go to /tmp): one layer, and
# one layer with random rotations of the training slices.
ablation() {
  local out="${TPOSE_ABLATION_OUT:-/tmp/tpose-ablation}" f
  mkdir -p models/logs/ablation "$out"
  for f in eth hotel univ zara1 zara2; do
    for extra in "" "--rotate"; do
      local name="$f-pose-l1${extra:+-rotate}"
      echo "== ablation $name" >&2
      $T train --data "$D/eth-ucy/$f/train" --val "$D/eth-ucy/$f/val" --variant pose --layers 1 $extra \
        --out "$out/$name.onnx" --epochs 10 --epochs2 4 --stride 3 --patience 4 --seed 0 --quiet \
        > "models/logs/ablation/$name.json" 2> "models/logs/ablation/$name.log"
    done
    # Half the learning rates, longer, more patience.
    echo "== ablation $f-pose-l1-slow" >&2
    $T train --data "$D/eth-ucy/$f/train" --val "$D/eth-ucy/$f/val" --variant pose --layers 1 \
      --lr 0.0005 --lr2 0.0003 --out "$out/$f-pose-l1-slow.onnx" --epochs 24 --epochs2 6 --stride 3 \
      --patience 8 --seed 0 --quiet \
      > "models/logs/ablation/$f-pose-l1-slow.json" 2> "models/logs/ablation/$f-pose-l1-slow.log"
  done
  $T eval --benchmark eth-ucy --predictor "$out/{fold}-pose-l1-slow.onnx" --json \
    > models/logs/ablation/benchmark-eth-ucy-pose-l1-slow.json
}

# L-CAS: the laser tracker's positions jitter, so the correction's base is the mean of the last 6
# displacements (6: the best cvK on the training persons, `eval --part train --predictor cvK`).
# Since session 12 also the ETH/UCY models' weight average and 64 units (validation ADE over
# seeds 0-2: pose 0.686 / 0.688 / 0.685 against 0.697 / 0.688 / 0.695, 2d 0.675 / 0.680 / 0.677
# against 0.685 / 0.694 / 0.673).
lcas() {
  local v
  for v in pose 2d; do
    run "lcas-$v" --data "$D/lcas" --val-fraction 0.33 --variant "$v" --out "models/lcas-$v.onnx" \
      --epochs 14 --epochs2 6 --stride 2 --patience 5 --seed 0 --layers 1 "${ROLLOUT[@]}" --base-window 6 \
      "${AVERAGE[@]}" "${SIZE[@]}"
  done
}

# ATC: pose and tpose with rollout training over the 10 predicted seconds (validation ADE 1.31
# against 1.70 teacher-forced); 2d teacher-forced (1.55 against 1.60 with rollout training).
# All three with base window 4: cv4 and cv5 tie as the best cvK on the training persons (1.354
# against constant velocity's 1.629 m). Since session 12 also the ETH/UCY models' weight average
# and 64 units (10 s ADE over seeds 0-2: pose 1.234 / 1.234 / 1.237 against 1.261 / 1.248 /
# 1.247, tpose 1.250 / 1.253 / 1.244 against 1.254 / 1.269 / 1.274, 2d 1.275 / 1.274 / 1.284
# against 1.284 / 1.281 / 1.286).
atc() {
  local v extra
  for v in 2d pose tpose; do
    extra=(--base-window 4 "${AVERAGE[@]}" "${SIZE[@]}")
    [ "$v" = 2d ] || extra+=(--rollout-steps 10 --rollout-weight 30)
    run "atc-$v" --data "$D/atc" --val-fraction 0.2 --variant "$v" --position-mode absolute \
      --utc-offset-hours 9 --layers 1 --val-obs 5 --val-pred 10 --out "models/atc-$v.onnx" \
      --epochs 8 --epochs2 2 --stride 10 --patience 3 --seed 0 "${extra[@]}"
  done
}

# The 1σ / 2σ regions of every shipped model, fitted on all windows of its validation data
# (train fits them on at most 3000); rewrites only the files' metadata.
calibrate() {
  local f v m
  cal() { # name, model, flags…
    local name=$1; shift
    echo "== calibrate $name" >&2
    $T calibrate "$@" > "models/logs/calibrate-$name.json"
  }
  for f in eth hotel univ zara1 zara2; do
    for v in pose 2d; do cal "eth-ucy-$f-$v" "models/eth-ucy/$f-$v.onnx" --data "$D/eth-ucy/$f/val"; done
  done
  for m in default-eth-ucy default-l3; do
    cal "$m" "models/$m.onnx" --data "$D/eth-ucy/eth/val" --data "$D/eth-ucy/hotel/val/biwi_eth_val.txt"
  done
  for v in pose 2d; do cal "lcas-$v" "models/lcas-$v.onnx" --data "$D/lcas" --val-fraction 0.33; done
  for v in 2d pose tpose; do cal "atc-$v" "models/atc-$v.onnx" --data "$D/atc" --val-fraction 0.2; done
}

case "${1:-all}" in
  default) default ;;
  default-eth-ucy) default_eth_ucy ;;
  default-l3) default_l3 ;;
  eth-ucy-pose) eth_ucy pose ;;
  eth-ucy-2d) eth_ucy 2d ;;
  lcas) lcas ;;
  atc) atc ;;
  ablation) ablation ;;
  calibrate) calibrate ;;
  all) default; default_eth_ucy; default_l3; eth_ucy pose; eth_ucy 2d; lcas; atc; calibrate ;;
  *) echo "usage: $0 default|default-eth-ucy|default-l3|eth-ucy-pose|eth-ucy-2d|lcas|atc|ablation|calibrate|all" >&2; exit 2 ;;
esac
