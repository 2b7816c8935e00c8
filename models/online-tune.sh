#!/usr/bin/env bash
# How the online correction's scale bounds and first steps were chosen: `tpose-train eval
# --online` (the server's procedure, offline) on each site's VALIDATION part with its
# leave-one-out model (models/cross-site.sh), for a few settings of online.learning's
# scale_rate_start, min_scale and max_scale; never on the test parts.
#
# Usage: models/online-tune.sh [CROSS_SITE_OUT]  (default target/cross-site) → models/online/tuning.md
set -euo pipefail
cd "$(dirname "$0")/.."
export TPOSE_DATA="${TPOSE_DATA:-../shared/data}"
LOO="${1:-target/cross-site}"
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-target}"
cargo build --release --locked --bin tpose-train
B="$CARGO_TARGET_DIR/release"
OUT=models/online/tuning.md
{
  echo "# Tuning the online correction on the validation parts"
  echo
  echo "Made by \`models/online-tune.sh\`: \`tpose-train eval --online --site S --site-part val\` with"
  echo "each site's leave-one-out model, after a warm-up of 30 % of the predictions. Shares inside"
  echo "are pooled and at steps 3 / 5 / 12; areas are the mean 2σ ellipse (m²) served and of the"
  echo "per-step oracle. Targets 39.3 % and 86.5 %."
  echo
  echo "| site (val) | scale_rate_start, min_scale, max_scale | in 1σ % | 1σ at 3 / 5 / 12 | in 2σ % | 2σ at 3 / 5 / 12 | area served / oracle | ADE served ÷ cv |"
  echo "|---|---|---|---|---|---|---|---|"
  for site in eth-ucy atc lcas; do
    for set in "0.1 0.25 4" "0.1 0.05 4" "0.1 0.05 16" "0.3 0.05 16" "0.4 0.05 16"; do
      read -r start min max <<<"$set"
      "$B/tpose-train" eval --online --json --site "$site" --site-part val \
        --predictor "$LOO/loo-$site-files-long.onnx" --online-set "scale_rate_start=$start" \
        --online-set "min_scale=$min" --online-set "max_scale=$max" 2>/dev/null |
        python3 models/online_tune_row.py "$site" "$start, $min, $max"
    done
    # The mean's Hedge rate, faster than the default 0.5, with the default scales.
    "$B/tpose-train" eval --online --json --site "$site" --site-part val \
      --predictor "$LOO/loo-$site-files-long.onnx" --online-set weight_rate=2 2>/dev/null |
      python3 models/online_tune_row.py "$site" "0.4, 0.05, 16; weight_rate 2"
  done
  echo
  echo "The defaults are the rows 0.4, 0.05, 16: of these settings the one closest to both targets"
  echo "at every reported step on every site's val part. Not within 3 points there: L-CAS's 1σ region"
  echo "at step 12 (35.3 %; its val part is short, and L-CAS's errors lie far past its fitted radii, to"
  echo "be learnt from a few hundred predictions). Smaller starting steps leave L-CAS's 2σ region far"
  echo "short; the price of the default is ETH/UCY's 2σ area above the oracle's. A faster Hedge rate for"
  echo "the mean (weight_rate 2) helps ATC and costs ETH/UCY and L-CAS: the default stays 0.5."
} > "$OUT"
echo "wrote $OUT" >&2
