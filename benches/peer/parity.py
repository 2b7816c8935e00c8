"""Do tpose-server and the Python peer predict alike? Mean-mode Predict on real tracks, both servers.

Usage: parity.py TPOSE_ADDR PEER_ADDR DATA_FILE (eth-ucy format). Prints the largest distance
between the two mean predictions over 12 steps, and exits non-zero if it exceeds 1 cm or if the
1-sigma / 2-sigma region radii of a sampled prediction differ (same speed class, same radii).
"""
import collections
import math
import os
import sys

import grpc

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from server import pb, rpc  # noqa: E402


def tracks(path):
    by = collections.defaultdict(list)
    for line in open(path):
        f = line.split()
        if len(f) >= 4:
            by[f[1]].append((float(f[0]) / 25.0, float(f[2]), float(f[3])))
    return [sorted(v) for v in by.values() if len(v) >= 12]


def main():
    a, b, path = sys.argv[1:4]
    stubs = [rpc.PredictorStub(grpc.insecure_channel(x)) for x in (a, b)]
    worst, n, radii_differ = 0.0, 0, 0
    for tr in tracks(path)[:20]:
        pts = tr[:11]
        hist = [pb.TimedPose(t=0.4 * i, x=x, y=y,
                             yaw=math.atan2(pts[i + 1][2] - y, pts[i + 1][1] - x))
                for i, (_, x, y) in enumerate(pts[:10])]
        opts = pb.PredictionOptions(horizon_steps=12, samples=1, mode=pb.ROLLOUT_MODE_MEAN)
        req = pb.PredictRequest(track_id="p", history=hist, options=opts)
        p, q = (s.Predict(req).prediction.steps for s in stubs)
        d = max(((u.x - v.x) ** 2 + (u.y - v.y) ** 2) ** 0.5 for u, v in zip(p, q))
        worst, n = max(worst, d), n + 1
        opts = pb.PredictionOptions(horizon_steps=12, samples=20, mode=pb.ROLLOUT_MODE_SAMPLED)
        req = pb.PredictRequest(track_id="p", history=hist, options=opts)
        p, q = (s.Predict(req).prediction.steps for s in stubs)
        radii = lambda st: [(u.region_radius_1sigma, u.region_radius_2sigma) for u in st]  # noqa: E731
        radii_differ += radii(p) != radii(q)
    print(f"peer vs tpose-server, mean mode, {n} tracks: max difference {worst * 1000:.3f} mm; "
          f"sampled-mode region radii differ in {radii_differ} of {n}")
    sys.exit(0 if worst < 0.01 and radii_differ == 0 else 1)


if __name__ == "__main__":
    main()
