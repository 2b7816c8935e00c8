#!/usr/bin/env bash
# Installs (once) the Debian packages the tests run: nginx, prometheus, iproute2 (ip), nodejs and npm.
# Usage: tests/deploy/need.sh COMMAND... (nginx, prometheus, promtool, ip, node, npm); prints nothing on success.
# Tests run in parallel: one install at a time (a lock), and what another test installed
# meanwhile is not installed again.
set -euo pipefail
declare -A pkg=([nginx]=nginx [prometheus]=prometheus [promtool]=prometheus [ip]=iproute2 [node]=nodejs [npm]=npm)
missing() {
  local m=()
  for c in "$@"; do
    command -v "$c" >/dev/null 2>&1 || [ -x "/usr/sbin/$c" ] || m+=("${pkg[$c]:-$c}")
  done
  echo "${m[*]}"
}
[ -z "$(missing "$@")" ] && exit 0
exec 9>"${TMPDIR:-/tmp}/tpose-need.lock"
flock 9
todo="$(missing "$@")"
[ -z "$todo" ] && exit 0
sudo=""
[ "$(id -u)" -eq 0 ] || sudo="sudo"
export DEBIAN_FRONTEND=noninteractive
# apt's own lock too: wait for another apt (not a test) rather than fail.
apt=(-o DPkg::Lock::Timeout=600)
$sudo apt-get "${apt[@]}" update -q >&2
# shellcheck disable=SC2086
$sudo apt-get "${apt[@]}" install -y -q --no-install-recommends $todo >&2
