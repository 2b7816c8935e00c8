#!/usr/bin/env bash
# Installs (once) the node packages of the tests from package-lock.json (and Node.js itself
# when missing, as tests/deploy/need.sh does) and prints the folder of their node_modules. Location: $CARGO_TARGET_DIR/tpose-node or target/tpose-node.
# Tests run in parallel: one installer at a time (a lock beside the folder).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
dir="${CARGO_TARGET_DIR:-$here/../../target}/tpose-node"
stamp="$dir/.package-lock.json"
if ! cmp -s "$here/package-lock.json" "$stamp" 2>/dev/null; then
  mkdir -p "$dir"
  exec 9>"$dir.lock"
  flock 9
  if ! cmp -s "$here/package-lock.json" "$stamp" 2>/dev/null; then
    "$here/../deploy/need.sh" node npm
    cp "$here/package.json" "$here/package-lock.json" "$dir/"
    (cd "$dir" && npm ci --ignore-scripts --no-audit --no-fund --loglevel=error >&2)
    cp "$here/package-lock.json" "$stamp"
  fi
fi
echo "$dir/node_modules"
