"""A check of the derived fp32 peak: the best single-threaded SGEMM on this machine (numpy's
OpenBLAS, 2048 × 2048 × 2048, one thread), in GFLOP/s. A derived peak below this would be wrong;
a good BLAS kernel reaches 70-90 % of the true one.

Usage: gemm_check.py  (set OPENBLAS_NUM_THREADS=1). Prints one JSON line.
"""
import json
import time

import numpy as np


def main():
    n = 2048
    rng = np.random.default_rng(0)
    a = rng.random((n, n), dtype=np.float32)
    b = rng.random((n, n), dtype=np.float32)
    a @ b
    best = min(_timed(a, b) for _ in range(10))
    blas = np.show_config(mode="dicts").get("Build Dependencies", {}).get("blas", {})
    print(json.dumps({"blas": f"{blas.get('name', '?')} {blas.get('version', '')}".strip(),
                      "n": n, "gflops": round(2 * n ** 3 / best / 1e9, 1)}))


def _timed(a, b):
    t = time.perf_counter()
    a @ b
    return time.perf_counter() - t


if __name__ == "__main__":
    main()
