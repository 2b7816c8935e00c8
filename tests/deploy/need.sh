#!/usr/bin/env bash
# Installs (once) the Debian packages the deployment tests run: nginx and prometheus.
# Usage: tests/deploy/need.sh COMMAND... (nginx, prometheus); prints nothing on success.
set -euo pipefail
declare -A pkg=([nginx]=nginx [prometheus]=prometheus [promtool]=prometheus)
missing=()
for c in "$@"; do
  command -v "$c" >/dev/null 2>&1 || [ -x "/usr/sbin/$c" ] || missing+=("${pkg[$c]:-$c}")
done
[ ${#missing[@]} -eq 0 ] && exit 0
sudo=""
[ "$(id -u)" -eq 0 ] || sudo="sudo"
export DEBIAN_FRONTEND=noninteractive
$sudo apt-get update -q >&2
$sudo apt-get install -y -q --no-install-recommends "${missing[@]}" >&2
