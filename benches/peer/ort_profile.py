"""Where onnxruntime's step time goes: its own profiler over 400 calls of one batch size, one
intra-op thread, the median kernel time of each node (µs). Beside tract's op profile in the README.

Usage: ort_profile.py MODEL.onnx [BATCH]   (default batch 1024)
"""
import collections
import json
import os
import sys

import numpy as np
import onnxruntime as ort


def main():
    path, batch = sys.argv[1], int(sys.argv[2]) if len(sys.argv) > 2 else 1024
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    so.enable_profiling = True
    so.profile_file_prefix = "/tmp/ort-profile"
    sess = ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])
    meta = sess.get_modelmeta().custom_metadata_map
    layers, hidden = int(meta["tpose.layers"]), int(meta["tpose.hidden"])
    f = len(json.loads(meta["tpose.features"])["mean"])
    st = np.full((layers, batch, hidden), 0.1, np.float32)
    feeds = {"features": np.full((batch, f), 0.1, np.float32), "h": st, "c": st}
    for _ in range(400):
        sess.run(None, feeds)
    trace = sess.end_profiling()
    times = collections.defaultdict(list)
    for e in json.load(open(trace)):
        if e.get("cat") == "Node" and e["name"].endswith("_kernel_time"):
            times[(e["name"][: -len("_kernel_time")], e["args"].get("op_name"))].append(e["dur"])
    os.remove(trace)
    total = 0.0
    for (name, op), d in times.items():
        med = float(np.median(d))
        total += med
        print(f"{med:8.1f} µs  {op:12s} {name}")
    print(f"{total:8.1f} µs  in all ({ort.__version__}, batch {batch})")


if __name__ == "__main__":
    main()
