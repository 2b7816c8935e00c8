"""The exported step model in onnxruntime with one intra-op thread, at batch 1, 20, 256 and 1024
(inputs as numpy arrays, outputs back as numpy arrays: what a Python server pays per call).

Usage: ort_bench.py MODEL.onnx...  Prints JSON lines like benches/step/main.rs's.
       ort_bench.py --serve        Times blocks on request, for benches/step/main.rs's paired mode
                                   (TPOSE_STEP_PAIRED): each stdin line {"model", "batch",
                                   "seconds"} is answered by one line {"median_us", "calls"}.
"""
import json
import os
import sys
import time

import numpy as np
import onnxruntime as ort


def session(path):
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    sess = ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])
    meta = sess.get_modelmeta().custom_metadata_map
    layers, hidden = int(meta["tpose.layers"]), int(meta["tpose.hidden"])
    f = len(json.loads(meta["tpose.features"])["mean"])
    return sess, layers, hidden, f


def feeds(layers, hidden, f, b):
    """The inputs benches/step/main.rs gives tract: the same values, the same shapes."""
    x = ((np.arange(b * f) % 7 - 3.0) * 0.3).astype(np.float32).reshape(b, f)
    st = ((np.arange(layers * b * hidden) % 11 - 5.0) * 0.05).astype(np.float32)
    st = st.reshape(layers, b, hidden)
    return {"features": x, "h": st, "c": st}


def block(sess, inputs, seconds, min_calls=50):
    """The median time of one call (µs) over at least `min_calls` calls and `seconds`, after
    5 untimed ones (as benches/step/main.rs's time_step)."""
    for _ in range(5):
        sess.run(None, inputs)
    t, t0 = [], time.perf_counter()
    while len(t) < min_calls or time.perf_counter() - t0 < seconds:
        s = time.perf_counter()
        sess.run(None, inputs)
        t.append((time.perf_counter() - s) * 1e6)
    return float(np.median(t)), len(t)


def serve():
    sessions, inputs = {}, {}
    for line in sys.stdin:
        req = json.loads(line)
        path, b = req["model"], int(req["batch"])
        if path not in sessions:
            sessions[path] = session(path)
        sess, layers, hidden, f = sessions[path]
        if (path, b) not in inputs:
            inputs[(path, b)] = feeds(layers, hidden, f, b)
        med, calls = block(sess, inputs[(path, b)], float(req["seconds"]),
                           int(req.get("min_calls", 50)))
        print(json.dumps({"median_us": round(med, 2), "calls": calls,
                          "engine": "onnxruntime " + ort.__version__}), flush=True)


def main():
    if sys.argv[1:] == ["--serve"]:
        serve()
        return
    for path in sys.argv[1:]:
        sess, layers, hidden, f = session(path)
        for b in (1, 20, 256, 1024):
            med, calls = block(sess, feeds(layers, hidden, f, b), 0.5)
            print(json.dumps({"engine": "onnxruntime " + ort.__version__,
                              "model": os.path.basename(path), "layers": layers, "batch": b,
                              "median_us": round(med, 1), "calls": calls}))


if __name__ == "__main__":
    main()
