#!/usr/bin/env bash
# Builds deploy/Dockerfile unchanged with podman on a machine with no Docker engine and no image
# registry, runs the image, and checks it like a user would: health SERVING (the image's own
# HEALTHCHECK), the grpcurl smoke test (reflection only) and a Python client streaming real
# tracks, then SIGTERM and exit code 0. Built in Docker format: OCI images drop HEALTHCHECK. Prints the image size. Slow (minutes), so not in .ci/run;
# its output is recorded in deploy/README.md.
#
#   deploy/test-image.sh            (as root; reads $TPOSE_DATA, default ../shared/data)
#
# Stand-in base images: the registry is unreachable, so the two images the Dockerfile names are
# made here from Debian packages under their exact names (debian:bookworm-slim from debootstrap;
# rust:1.95-slim-bookworm from debootstrap plus this machine's rustup toolchain, laid out as in
# the official image). The build stage reads crates from this machine's cargo registry (offline),
# overlay-mounted so nothing leaks back.
set -euo pipefail
cd "$(dirname "$0")/.."
repo="$PWD"
data="${TPOSE_DATA:-$repo/../shared/data}"
image="localhost/tpose:test"
work="${TPOSE_IMAGE_WORK:-/var/tmp/tpose-image}"
mkdir -p "$work"
step() { echo "== $*"; }

# shellcheck source=deploy/image-bases.sh
. deploy/image-bases.sh

step "build deploy/Dockerfile (offline crates from ~/.cargo/registry)"
build_image deploy/Dockerfile "$image" "$work/build.log"

port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
step "run: podman run -p 127.0.0.1:$port:50051"
podman rm -f tpose-image-test >/dev/null 2>&1 || true
podman run -d --name tpose-image-test --read-only -e TPOSE_REPLICA_ID=image-test \
  -p "127.0.0.1:$port:50051" "$image" >/dev/null
cleanup() { podman rm -f tpose-image-test >/dev/null 2>&1 || true; }
trap cleanup EXIT
for i in $(seq 1 60); do
  if podman healthcheck run tpose-image-test >/dev/null 2>&1; then break; fi
  [ "$i" -lt 60 ] || { podman logs tpose-image-test | tail -20; echo "never healthy"; exit 1; }
  sleep 1
done
echo "HEALTHCHECK (tpose-server healthcheck in the container): SERVING after ${i} s"
podman exec tpose-image-test id

step "grpcurl smoke test and a Python client streaming real tracks, against the container"
py="$(tests/py/venv.sh)"
tests/py/grpcurl_smoke.sh "127.0.0.1:$port" "$(dirname "$py")/grpcurl"
"$py" tests/py/client_test.py "127.0.0.1:$port" "$data/eth-ucy/hotel/test/biwi_hotel.txt"

step "stop: SIGTERM, drain, exit code"
podman stop -t 20 tpose-image-test >/dev/null
code=$(podman inspect tpose-image-test --format '{{.State.ExitCode}}')
echo "exit code after SIGTERM: $code"
[ "$code" = 0 ]
echo "image OK: $image, $(( size / 1000000 )) MB"
