"""The exported step model in onnxruntime with one intra-op thread, at batch 1, 20, 256 and 1024
(inputs as numpy arrays, outputs back as numpy arrays: what a Python server pays per call).

Usage: ort_bench.py MODEL.onnx...  Prints JSON lines like benches/step.rs's.
"""
import json
import os
import sys
import time

import numpy as np
import onnxruntime as ort


def main():
    for path in sys.argv[1:]:
        so = ort.SessionOptions()
        so.intra_op_num_threads = 1
        so.inter_op_num_threads = 1
        sess = ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])
        meta = sess.get_modelmeta().custom_metadata_map
        layers, hidden = int(meta["tpose.layers"]), int(meta["tpose.hidden"])
        f = len(json.loads(meta["tpose.features"])["mean"])
        for b in (1, 20, 256, 1024):
            x = ((np.arange(b * f) % 7 - 3.0) * 0.3).astype(np.float32).reshape(b, f)
            st = ((np.arange(layers * b * hidden) % 11 - 5.0) * 0.05).astype(np.float32)
            st = st.reshape(layers, b, hidden)
            feeds = {"features": x, "h": st, "c": st}
            for _ in range(5):
                sess.run(None, feeds)
            t, t0 = [], time.perf_counter()
            while len(t) < 50 or time.perf_counter() - t0 < 0.5:
                s = time.perf_counter()
                sess.run(None, feeds)
                t.append((time.perf_counter() - s) * 1e6)
            print(json.dumps({"engine": "onnxruntime " + ort.__version__,
                              "model": os.path.basename(path), "layers": layers, "batch": b,
                              "median_us": round(float(np.median(t)), 1), "calls": len(t)}))


if __name__ == "__main__":
    main()
