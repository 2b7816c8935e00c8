# Sourced by deploy/test-image.sh and deploy/test-adapt-image.sh (with `step`, `$work` set, in
# the repository's root): podman and its tools, a containers.conf this machine's root can use,
# and the two stand-in base images the Dockerfiles name (the registry is unreachable here):
# debian:bookworm-slim from debootstrap, rust:1.95-slim-bookworm from debootstrap plus this
# machine's rustup toolchain, laid out as in the official image. Then `build_image DOCKERFILE
# IMAGE LOG` builds one of them in Docker format with this machine's crates, offline, and sets
# `size` (bytes).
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


# Builds DOCKERFILE as IMAGE (Docker format: OCI drops HEALTHCHECK), the crates read offline from
# this machine's registry (overlay-mounted: nothing leaks back); its output in LOG.
build_image() {
  local dockerfile=$1 image=$2 log=$3 t0
  printf '[net]\noffline = true\n' > "$work/cargo-offline.toml"
  t0=$(date +%s)
  podman build --pull=never --format docker -f "$dockerfile" -t "$image" \
    -v "$HOME/.cargo/registry:/usr/local/cargo/registry:O" \
    -v "$work/cargo-offline.toml:/usr/local/cargo/config.toml:ro" \
    . > "$log" 2>&1 || { tail -40 "$log"; exit 1; }
  echo "built in $(( $(date +%s) - t0 )) s"
  size=$(podman image inspect "$image" --format '{{.Size}}')
  echo "image $image: $(( size / 1000000 )) MB"
}
