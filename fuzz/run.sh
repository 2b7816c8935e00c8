#!/usr/bin/env bash
# Every fuzz target for RUNS executions (default 1 000 000) from its seeds, then a table of
# executions, time and crashes:  fuzz/run.sh [RUNS] [TARGET ...]  → fuzz/results.md
# Needs a nightly toolchain (rustup's `nightly`) and cargo-fuzz (installed here if missing).
# Crashes are kept in fuzz/artifacts/<target>/ (replay one: cargo +nightly fuzz run TARGET FILE).
set -uo pipefail
cd "$(dirname "$0")"
runs="${1:-1000000}"
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(track_frames predict_request data_loaders model_meta config_loader)
export TPOSE_DATA="${TPOSE_DATA:-$(cd ../.. && pwd)/shared/data}"
command -v cargo-fuzz >/dev/null || cargo install cargo-fuzz --locked
# No unsafe code in the workspace (forbid(unsafe_code)): the sanitizer finds little that a
# panic does not; without it the targets run about twice as fast. Debug assertions stay on,
# so integer overflow is a finding.
flags=(--release --debug-assertions --sanitizer none)
py="$(CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-../target}" ../tests/py/venv.sh)"
# The targets build in fuzz/target, apart from the project's builds.
unset CARGO_TARGET_DIR
cargo +nightly fuzz build "${flags[@]}" >&2 || exit 1
"$py" seeds.py
# The loaders read the real files as seeds, where they are (never copied into the corpus).
data_seeds=()
for d in eth-ucy/zara1/val lcas atc; do
  [ -d "$TPOSE_DATA/$d" ] && data_seeds+=("$TPOSE_DATA/$d")
done
out=results.md
{
  echo "# Fuzzing results"
  echo
  echo "\`fuzz/run.sh $runs\` at commit $(git rev-parse --short HEAD) on $(date -u +%Y-%m-%d), $(rustc +nightly --version), cargo-fuzz $(cargo fuzz --version | awk '{print $2}'), libFuzzer, ${flags[*]}; $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)."
  echo
  echo "| target | executions | seconds | exec/s | corpus | crashes |"
  echo "|---|---|---|---|---|---|"
} > "$out.new"
status=0
for t in "${targets[@]}"; do
  mkdir -p "corpus/$t" "artifacts/$t"
  seeds=()
  [ "$t" = data_loaders ] && seeds=("${data_seeds[@]}")
  log="artifacts/$t/run.log"
  t0=$(date +%s)
  cargo +nightly fuzz run "${flags[@]}" "$t" "corpus/$t" "${seeds[@]}" -- \
    -runs="$runs" -max_len=8192 -timeout=10 -rss_limit_mb=4096 -print_final_stats=1 \
    > "$log" 2>&1
  rc=$?
  secs=$(( $(date +%s) - t0 ))
  execs=$(awk '/stat::number_of_executed_units/ {print $NF}' "$log" | tail -1)
  crashes=$(find "artifacts/$t" -type f \( -name 'crash-*' -o -name 'timeout-*' -o -name 'oom-*' \) | wc -l)
  corpus=$(find "corpus/$t" -type f | wc -l)
  rate=$(awk -v e="${execs:-0}" -v s="$secs" 'BEGIN { printf "%.0f", (s > 0 ? e / s : 0) }')
  echo "| \`$t\` | ${execs:-?} | $secs | $rate | $corpus | $crashes |" >> "$out.new"
  echo "$t: rc $rc, ${execs:-?} executions in $secs s, $crashes crashes" >&2
  [ "$rc" -eq 0 ] && [ "$crashes" -eq 0 ] || status=1
done
mv "$out.new" "$out"
cat "$out"
exit $status
