"""Writes the fuzz targets' seed inputs into fuzz/corpus/<target>/ (fuzz/run.sh calls it).

Real-looking frames and Predicts encoded with the project's own stubs (tests/py/tpose_stubs.py),
the shipped default model's metadata, and the shipped configuration files. The data loaders are
seeded straight from $TPOSE_DATA's files by run.sh (read, never copied).
"""
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
sys.path.insert(0, os.path.join(ROOT, "tests", "py"))
from tpose_stubs import pb  # noqa: E402


def put(target, name, data):
    d = os.path.join(HERE, "corpus", target)
    os.makedirs(d, exist_ok=True)
    with open(os.path.join(d, name), "wb") as f:
        f.write(data if isinstance(data, bytes) else data.encode())


def walk(n, t0=0.0, vx=0.5, y=0.0):
    return [(t0 + 0.4 * k, vx * k, y) for k in range(n)]


def frame(k, people, history=0, options=None, ended=()):
    poses = []
    for i in range(people):
        t, x, y = walk(k + 1, y=float(i))[-1]
        o = pb.Observation(track_id=f"p{i}", x=x, y=y, yaw=0.1 * i)
        for (ht, hx, hy) in walk(k, y=float(i))[-history:] if history else []:
            o.history.add(t=ht, x=hx, y=hy)
        poses.append(o)
    f = pb.TrackRequest(stamp=0.4 * k, poses=poses, frame_id=f"f{k}",
                        ended_track_ids=list(ended))
    if options is not None:
        f.options.CopyFrom(options)
    return f.SerializeToString()


def stream(frames):
    out = b""
    for b in frames:
        out += len(b).to_bytes(2, "little") + b
    return out


opts = pb.PredictionOptions(horizon_steps=6, samples=4, seed=7)
put("track_frames", "walk", stream([frame(k, 2, options=opts if k == 0 else None) for k in range(6)]))
put("track_frames", "rewarm", stream([frame(8, 3, history=8, options=opts), frame(9, 3),
                                      frame(10, 2, ended=["p2"])]))
put("track_frames", "modes", stream([frame(k, 1, options=pb.PredictionOptions(
    horizon_steps=4, samples=2, mode=m, return_samples=True) if k == 0 else None)
    for k, m in zip(range(5), [1, 2, 0, 0, 0])]))

req = pb.PredictRequest(track_id="w")
for (t, x, y) in walk(8):
    req.history.add(t=t, x=x, y=y)
req.options.CopyFrom(opts)
put("predict_request", "walk", req.SerializeToString())

try:
    import onnxruntime as ort
    meta = ort.InferenceSession(os.path.join(ROOT, "models", "default.onnx"),
                                providers=["CPUExecutionProvider"]).get_modelmeta()
    props = meta.custom_metadata_map
    put("model_meta", "default", "".join(f"{k}={v}\n" for k, v in sorted(props.items())))
except Exception as e:  # the seed is a help, not a need
    print(f"model_meta seed skipped: {e}", file=sys.stderr)

import re
cm = open(os.path.join(ROOT, "deploy", "k8s", "configmap.yaml")).read()
toml = "\n".join(l[4:] for l in cm.split("tpose.toml: |", 1)[1].splitlines())
put("config_loader", "configmap", toml)
readme = open(os.path.join(ROOT, "README.md")).read()
for i, block in enumerate(re.findall(r"```toml\n(.*?)```", readme, re.S)):
    put("config_loader", f"readme-{i}", block)
put("config_loader", "limits", "samples = 8\n[limits]\nmax_sessions = 4\n[quotas.default]\n"
    "sessions = 2\nframes_per_s = 10.0\n[quotas.clients.robot]\ntracks = 5\n")
