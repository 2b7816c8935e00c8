#!/usr/bin/env bash
# Makes (once) the Python virtual environment the tests use and prints its python's path.
# Location: $TPOSE_VENV, default $CARGO_TARGET_DIR/tpose-venv or target/tpose-venv.
# Tests run in parallel: one maker at a time (a lock beside the venv).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
venv="${TPOSE_VENV:-${CARGO_TARGET_DIR:-$here/../../target}/tpose-venv}"
stamp="$venv/.requirements"
if ! cmp -s "$here/requirements.txt" "$stamp" 2>/dev/null; then
  mkdir -p "$(dirname "$venv")"
  exec 9>"$venv.lock"
  flock 9
  if ! cmp -s "$here/requirements.txt" "$stamp" 2>/dev/null; then
    python3 -m venv "$venv" >&2
    "$venv/bin/pip" install --quiet --disable-pip-version-check -r "$here/requirements.txt" >&2
    cp "$here/requirements.txt" "$stamp"
  fi
fi
echo "$venv/bin/python"
