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

step "packages: podman buildah runc debootstrap"
need=()
for c in podman buildah runc debootstrap fuse-overlayfs; do command -v "$c" >/dev/null || need+=("$c"); done
if [ ${#need[@]} -gt 0 ]; then
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q --no-install-recommends "${need[@]}" >/dev/null
fi

# Root here cannot raise rlimits, and crun rejects this machine's hybrid cgroups (STACK.md).
export CONTAINERS_CONF="$work/containers.conf"
cat > "$CONTAINERS_CONF" <<'EOF'
[containers]
default_ulimits = ["nofile=20000:20000", "nproc=32768:32768"]
[engine]
runtime = "runc"
cgroup_manager = "cgroupfs"
EOF

mirror="$(sed -n 's/^URIs: *//p' /etc/apt/sources.list.d/debian.sources 2>/dev/null | head -1)"
mirror="${mirror:-http://deb.debian.org/debian}"

base() { # name, rootfs, extra debootstrap packages
  local name=$1 root=$2 include=${3:-}
  if podman image exists "$name"; then return; fi
  step "stand-in base image $name (debootstrap from $mirror)"
  rm -rf "$root"
  debootstrap --variant=minbase ${include:+--include=$include} bookworm "$root" "$mirror" >/dev/null
  rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/*
}

slim=docker.io/library/debian:bookworm-slim
base "$slim" "$work/slim"
if ! podman image exists "$slim"; then
  tar -C "$work/slim" -c . | podman import --change 'CMD ["bash"]' - "$slim" >/dev/null
fi

rust=docker.io/library/rust:1.95-slim-bookworm
if ! podman image exists "$rust"; then
  base "$rust" "$work/rust" ca-certificates,gcc,libc6-dev
  tc="$(rustc --print sysroot)" # the repository's rust-toolchain.toml picks 1.95.0
  "$tc/bin/rustc" --version | grep -q '^rustc 1\.95\.' || { echo "need rustc 1.95 here"; exit 1; }
  dest="$work/rust/usr/local/rustup/toolchains/1.95.0-x86_64-unknown-linux-gnu"
  mkdir -p "$dest" "$work/rust/usr/local/cargo/bin"
  (cd "$(readlink -f "$tc")" && tar -c --exclude=./share/doc .) | tar -C "$dest" -x
  # The tools themselves on PATH, not rustup's proxies: a proxy would try to sync the channel
  # over the network (the official image's rustup has it installed already).
  for p in cargo rustc rustdoc rustfmt cargo-fmt cargo-clippy clippy-driver; do
    ln -sf "/usr/local/rustup/toolchains/1.95.0-x86_64-unknown-linux-gnu/bin/$p" "$work/rust/usr/local/cargo/bin/$p"
  done
  tar -C "$work/rust" -c . | podman import \
    --change 'ENV RUSTUP_HOME=/usr/local/rustup' --change 'ENV CARGO_HOME=/usr/local/cargo' \
    --change 'ENV PATH=/usr/local/cargo/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    - "$rust" >/dev/null
fi

step "build deploy/Dockerfile (offline crates from ~/.cargo/registry)"
printf '[net]\noffline = true\n' > "$work/cargo-offline.toml"
t0=$(date +%s)
podman build --pull=never --format docker -f deploy/Dockerfile -t "$image" \
  -v "$HOME/.cargo/registry:/usr/local/cargo/registry:O" \
  -v "$work/cargo-offline.toml:/usr/local/cargo/config.toml:ro" \
  . > "$work/build.log" 2>&1 || { tail -40 "$work/build.log"; exit 1; }
echo "built in $(( $(date +%s) - t0 )) s"
size=$(podman image inspect "$image" --format '{{.Size}}')
echo "image $image: $(( size / 1000000 )) MB"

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
