"""Replays ATC hours through a running tpose server as a robot's tracker would stream them.

Usage: atc_replay.py HOST:PORT ATC_FILE... [--hold-out 0.2] [--pace X] [--t0 T]

An ETH/UCY text file (`.txt`) replays the same way, its frames (25 a second) from time T: the
people of another site, for a site that changes.

One Track stream per file (hour), each frame sent after the answer to the one before (the wall
clock compressed; the frames keep ATC's own unix stamps). ATC's rows are 1 Hz per person but not
aligned between persons: rows are grouped into frames of 0.1 s (a pose's time moves by at most
0.05 s). Yaw is ATC's motion angle. A person's track is ended (`ended_track_ids`) in the frame
after their last row. `--pace X`: frames at X times ATC's own rate instead of as fast as
answered (a stream that stays open while a model is promoted). The persons held out (by the loaders' hash of `<file stem>#<person>`, the
split of `tpose_core::data::split`) are not replayed. Prints one JSON line per file, with an
independent scoring of the answers by this client: each predicted step's mean against the person's
own rows at that time (interpolated between rows at most 2 s apart), beside constant velocity
from the person's last two rows before the frame (`client_error_m`, `client_cv_error_m`).
"""
import bisect
import json
import math
import os
import sys
import time

import grpc

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "tests", "py"))
from tpose_stubs import pb, rpc  # noqa: E402


def fnv1a(s):
    h = 0xcbf29ce484222325
    for b in s.encode():
        h = ((h ^ b) * 0x100000001b3) & 0xFFFFFFFFFFFFFFFF
    return h


def as_frames(rows, last):
    """Rows bucketed by 0.1 s (`{bucket: {tid: pose}}`) as frames, each track ended in the frame
    after its last row."""
    ends = {}
    for tid, b in last.items():
        ends.setdefault(b + 1, []).append(tid)
    keys = sorted(set(rows) | set(ends))
    return [(k / 10.0, rows.get(k, {}), ends.get(k, [])) for k in keys]


def eth_ucy_frames(path, hold_out, t0):
    """An ETH/UCY text file (`frame person x y`, 25 frames a second) as frames from time `t0`;
    no yaw (the server takes it from the motion)."""
    stem = os.path.splitext(os.path.basename(path))[0]
    rows, last = {}, {}
    cut = int(hold_out * 10000)
    with open(path) as f:
        for line in f:
            v = line.split()
            if len(v) != 4:
                continue
            t, person, x, y = t0 + float(v[0]) / 25.0, v[1].split(".")[0], float(v[2]), float(v[3])
            tid = f"{stem}#{person}"
            if fnv1a(tid) % 10000 < cut:
                continue
            b = round(t * 10)
            rows.setdefault(b, {}).setdefault(tid, (x, y, None))
            last[tid] = b
    return as_frames(rows, last)


def frames(path, hold_out, t0=0.0):
    if path.endswith(".txt"):
        return eth_ucy_frames(path, hold_out, t0)
    stem = os.path.splitext(os.path.basename(path))[0]
    rows, last = {}, {}
    cut = int(hold_out * 10000)
    with open(path) as f:
        for line in f:
            v = line.strip().split(",")
            if len(v) != 6:
                continue
            t, person, x, y, _speed, angle = float(v[0]), v[1], float(v[2]), float(v[3]), v[4], float(v[5])
            tid = f"{stem}#{person}"
            if fnv1a(tid) % 10000 < cut:
                continue
            b = round(t * 10)
            per = rows.setdefault(b, {})
            if tid not in per:  # one pose per person per frame
                per[tid] = (x, y, angle)
            last[tid] = b
    return as_frames(rows, last)


def at(series, t):
    """The position of a person's rows `series` (time-ordered (t, x, y)) at `t`, None outside
    them or across a gap over 2 s."""
    times = [r[0] for r in series]
    i = bisect.bisect_left(times, t)
    if i < len(series) and abs(series[i][0] - t) < 1e-6:
        return series[i][1:]
    if i == 0 or i == len(series) or series[i][0] - series[i - 1][0] > 2.0:
        return None
    (t0, x0, y0), (t1, x1, y1) = series[i - 1], series[i]
    s = (t - t0) / (t1 - t0)
    return (x0 + (x1 - x0) * s, y0 + (y1 - y0) * s)


def score(predictions, series):
    """Summed errors (served, constant velocity) and the steps scored."""
    served = cv = 0.0
    n = 0
    for tid, stamp, steps in predictions:
        rows = series.get(tid, [])
        past = [r for r in rows if r[0] <= stamp + 1e-6][-2:]
        if len(past) < 2 or past[1][0] - past[0][0] > 2.0:
            continue
        (ta, xa, ya), (tb, xb, yb) = past
        vx, vy = (xb - xa) / (tb - ta), (yb - ya) / (tb - ta)
        for t, x, y in steps:
            truth = at(rows, t)
            if truth is None:
                continue
            served += math.hypot(x - truth[0], y - truth[1])
            cv += math.hypot(xb + vx * (t - tb) - truth[0], yb + vy * (t - tb) - truth[1])
            n += 1
    return served, cv, n


def replay(stub, path, hold_out, pace, t0=0.0):
    fr = frames(path, hold_out, t0)
    series = {}
    for stamp, poses, _ in fr:
        for tid, (x, y, _a) in poses.items():
            series.setdefault(tid, []).append((stamp, x, y))
    predictions = []
    got = {"file": os.path.basename(path), "frames": len(fr), "poses": 0, "predicted": 0,
           "errors": 0, "versions": set()}
    import threading
    answered = threading.Event()

    def requests():
        start = time.time()
        for i, (stamp, poses, ended) in enumerate(fr):
            if pace:
                time.sleep(max(0.0, start + (stamp - fr[0][0]) / pace - time.time()))
            req = pb.TrackRequest(stamp=stamp, ended_track_ids=ended)
            if i == 0:
                req.options.horizon_steps = 12
                req.options.samples = 1
                req.options.mode = pb.ROLLOUT_MODE_MEAN
            for tid, (x, y, a) in poses.items():
                if a is None:
                    req.poses.add(track_id=tid, x=x, y=y)
                else:
                    req.poses.add(track_id=tid, x=x, y=y, yaw=a)
            got["poses"] += len(poses)
            yield req
            answered.wait()
            answered.clear()

    t0 = time.time()
    for resp in stub.Track(requests(), metadata=[("x-session-key", "atc-replay")]):
        for r in resp.results:
            kind = r.WhichOneof("result")
            if kind == "prediction":
                got["predicted"] += 1
                got["versions"].add(r.prediction.model_version)
                predictions.append((r.track_id, resp.stamp,
                                    [(s.t, s.x, s.y) for s in r.prediction.steps]))
            elif r.error.code not in (pb.Error.CODE_WARMING_UP, pb.Error.CODE_SKIPPED):
                got["errors"] += 1
        if resp.HasField("frame_error"):
            got["errors"] += 1
        answered.set()
    got["seconds"] = round(time.time() - t0, 1)
    got["versions"] = sorted(got["versions"])
    served, cv, n = score(predictions, series)
    got["client_scored"] = n
    got["client_error_m"] = served / n if n else None
    got["client_cv_error_m"] = cv / n if n else None
    return got


def main():
    args = sys.argv[1:]
    opt = {"--hold-out": 0.2, "--pace": 0.0, "--t0": 0.0}
    for k in opt:
        if k in args:
            i = args.index(k)
            opt[k] = float(args[i + 1])
            del args[i:i + 2]
    addr, files = args[0], args[1:]
    stub = rpc.PredictorStub(grpc.insecure_channel(addr))
    for f in files:
        print(json.dumps(replay(stub, f, opt["--hold-out"], opt["--pace"], opt["--t0"])), flush=True)


if __name__ == "__main__":
    main()
