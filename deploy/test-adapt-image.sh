#!/usr/bin/env bash
# Builds deploy/adapt.Dockerfile (the site loop's job, `tpose-train adapt`) with podman, as
# deploy/test-image.sh builds the server's, and runs it as the manifests do, on volumes of its
# own: the seed (an empty models volume gets the shipped default, once; a served model is left
# alone), then one turn of the job as uid 10001 with a read-only root on a real deployment log
# (a tpose-server here streamed univ's test people by a Python client) and the training data
# read-only at /data: a verdict with both gates' numbers, verdicts.jsonl and the job's state in
# the models volume. Slow (a cold build of the trainer), so not in .ci/run.
#
#   deploy/test-adapt-image.sh      (as root; reads $TPOSE_DATA, default ../shared/data)
set -euo pipefail
cd "$(dirname "$0")/.."
repo="$PWD"
data="$(cd "${TPOSE_DATA:-$repo/../shared/data}" && pwd)"
image="localhost/tpose-train:test"
work="${TPOSE_IMAGE_WORK:-/var/tmp/tpose-image}"
mkdir -p "$work"
step() { echo "== $*"; }
# shellcheck source=deploy/image-bases.sh
. deploy/image-bases.sh

step "build deploy/adapt.Dockerfile (offline crates from ~/.cargo/registry)"
build_image deploy/adapt.Dockerfile "$image" "$work/adapt-build.log"

vols="$work/adapt-volumes"
rm -rf "$vols" && mkdir -p "$vols/models" "$vols/log"
chown 10001:10001 "$vols/models"
run() { podman run --rm --read-only --user 10001:10001 -v "$vols/models:/var/lib/tpose/models" "$@"; }
seed='test -f /var/lib/tpose/models/serving.onnx || tpose-train promote /opt/tpose/models/default.onnx /var/lib/tpose/models/serving.onnx'

step "seed: an empty models volume gets the shipped default; a served model is left alone"
run --entrypoint sh "$image" -c "$seed"
cmp "$vols/models/serving.onnx" models/default.onnx
echo "seeded: serving.onnx = models/default.onnx"
# A model the loop promoted since: the seed must not put the default back.
cp models/default-eth-ucy.onnx "$vols/models/serving.onnx"
run --entrypoint sh "$image" -c "$seed"
cmp "$vols/models/serving.onnx" models/default-eth-ucy.onnx
echo "second seed: left alone"

step "a real deployment log: tpose-server here, univ's test people (students001) replayed by a Python client"
cargo build --release --locked --bin tpose-server >&2
bin="${CARGO_TARGET_DIR:-target}/release"
port=$(python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
"$bin/tpose-server" --listen "127.0.0.1:$port" --metrics-listen "" \
  --model "default=$vols/models/serving.onnx" --set "log.dir=$vols/log" > "$work/adapt-server.log" 2>&1 &
server=$!
trap 'kill $server 2>/dev/null || true' EXIT
until "$bin/tpose-server" healthcheck "127.0.0.1:$port" 2>/dev/null; do sleep 0.2; done
py="$(tests/py/venv.sh)"
"$py" models/atc_replay.py "127.0.0.1:$port" "$data/eth-ucy/univ/test/students001.txt" > /dev/null
kill -TERM $server && wait $server || true
trap - EXIT
echo "log: $(ls "$vols/log" | wc -l) file(s)"

step "one turn of the job, as the CronJob runs it (short epochs: this checks the image, not the model)"
run -v "$vols/log:/var/lib/tpose/log:ro" -v "$data:/data:ro" "$image" \
  adapt --log /var/lib/tpose/log --served /var/lib/tpose/models/serving.onnx \
  --out /var/lib/tpose/models/adapt --min-new-tracks 1 --epochs 1 --epochs2 1 > "$work/verdict.json"
python3 - "$work/verdict.json" "$vols/models/adapt" <<'PY'
import json, os, sys
v = json.loads(open(sys.argv[1]).read().strip().splitlines()[-1])
assert v["site"]["windows"] > 0 and v["old_sites"]["served_ade"] > 0, v
assert os.path.exists(os.path.join(sys.argv[2], "verdicts.jsonl"))
assert os.path.exists(os.path.join(sys.argv[2], "adapt-state.json"))
print(f"verdict: {'passed' if v['passed'] else 'rejected'}; log {v['log_tracks']} tracks, "
      f"{v['rehearsed_tracks']} rehearsed; recent part ADE {v['site']['current']['ade']:.3f} -> "
      f"{v['site']['candidate']['ade']:.3f}; old sites {v['old_sites']['served_ade']:.3f} -> "
      f"{v['old_sites']['candidate_ade']:.3f}")
PY
step "a second turn with no new tracks trains nothing"
run -v "$vols/log:/var/lib/tpose/log:ro" -v "$data:/data:ro" "$image" \
  adapt --log /var/lib/tpose/log --served /var/lib/tpose/models/serving.onnx \
  --out /var/lib/tpose/models/adapt --min-new-tracks 1 > "$work/verdict2.json" 2> "$work/adapt2.log"
tail -1 "$work/adapt2.log"
echo "adapt image OK: $image, $(( size / 1000000 )) MB"
