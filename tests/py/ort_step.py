"""Runs one step of an exported tpose model in onnxruntime (one intra-op thread).

Usage: ort_step.py MODEL.onnx INPUT.json OUTPUT.json, where INPUT holds "features" [B, F],
"h" and "c" [L, B, H] as nested lists; OUTPUT gets "params", "h_out", "c_out" and the
onnxruntime version.
"""
import json
import sys

import numpy as np
import onnxruntime as ort


def main() -> None:
    model, inp, out = sys.argv[1:4]
    opts = ort.SessionOptions()
    opts.intra_op_num_threads = 1
    sess = ort.InferenceSession(model, opts, providers=["CPUExecutionProvider"])
    with open(inp) as f:
        data = json.load(f)
    feeds = {k: np.asarray(data[k], dtype=np.float32) for k in ("features", "h", "c")}
    params, h_out, c_out = sess.run(["params", "h_out", "c_out"], feeds)
    meta = sess.get_modelmeta().custom_metadata_map
    with open(out, "w") as f:
        json.dump(
            {
                "params": params.tolist(),
                "h_out": h_out.tolist(),
                "c_out": c_out.tolist(),
                "onnxruntime": ort.__version__,
                "variant": meta.get("tpose.variant"),
            },
            f,
        )


if __name__ == "__main__":
    main()
