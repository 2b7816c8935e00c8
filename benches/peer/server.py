"""The Python peer: the tpose.v1 API in grpcio + onnxruntime over the same exported ONNX file.

What a competent ML engineer would write instead of tpose-server, and the honest baseline of the
benchmarks (benches/run.sh): per-track LSTM state in a dict per stream, numpy-vectorised
sampling, one batched onnxruntime call per step per frame for all tracks x samples, a thread
pool for the streams (onnxruntime and numpy release the GIL while they compute).

Usage: server.py MODEL.onnx HOST:PORT [--threads N]  (prints "ready" when serving).
Implements Track (SAMPLED and MEAN modes; observations resampled onto the model's grid),
Predict and GetModelInfo; relative-position `pose` and `2d` models.
"""
import argparse
import json
import math
import os
import sys
from concurrent import futures

import grpc
import numpy as np
import onnxruntime as ort

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(ROOT, "tests", "py"))
from tpose_stubs import pb, rpc  # noqa: E402

Code = pb.Error.Code


class Model:
    """The ONNX step model and what its metadata says about its inputs."""

    def __init__(self, path, threads):
        so = ort.SessionOptions()
        so.intra_op_num_threads = threads
        so.inter_op_num_threads = 1
        self.sess = ort.InferenceSession(path, so, providers=["CPUExecutionProvider"])
        meta = self.sess.get_modelmeta().custom_metadata_map
        feats = json.loads(meta["tpose.features"])
        if feats["position_mode"] != "relative" or feats["variant"] not in ("pose", "2d"):
            raise SystemExit("the peer serves relative pose / 2d models")
        # The base of the predicted displacement (core/src/features/base.rs): the mean of the last K
        # displacements, behind the jitter gate when the model has one.
        self.base_window = int(feats.get("base_window", 1))
        self.base_gate = feats.get("base_gate")
        # Poses before the first prediction (FeatureSpec::min_history): with a gate, 2.
        self.min_history = 2 if self.base_gate is not None else max(2, self.base_window + 1)
        self.pose = feats["variant"] == "pose"
        self.mean = np.asarray(feats["mean"], np.float32)
        self.std = np.asarray(feats["std"], np.float32)
        self.dt = float(meta["tpose.dt"])
        self.layers = int(meta["tpose.layers"])
        self.hidden = int(meta["tpose.hidden"])
        self.sigma_scale = float(meta["tpose.sigma_scale"])
        # Calibrated 1-sigma / 2-sigma region radii per step (sampled mode), if fitted.
        self.regions = json.loads(meta["tpose.regions"]) if "tpose.regions" in meta else None
        self.meta = meta

    def radii(self, h, sampled, speed, smoothed):
        """The step's 1-sigma / 2-sigma region radii for a person last seen at `speed` m/s, whose
        history the jitter gate smoothed or not (core/src/region.rs, core/src/calibration.rs)."""
        if not (sampled and self.regions):
            return 1.0, 2.0
        classes = self.regions.get("smoothed") if smoothed else None
        classes = classes or self.regions["classes"]
        cls = next((c for c in classes if c["max_speed"] is None or speed < c["max_speed"]),
                   classes[-1])
        i = min(h, len(cls["inner"]) - 1)
        return cls["inner"][i], cls["outer"][i]

    def features(self, prev_xy, cur_xy, cur_yaw):
        """[n, F] normalised inputs: (dx, dy[, qz, qw]) of the shared feature definition (the
        quaternion of the yaw wrapped to (-pi, pi], so that qw >= 0)."""
        cur_yaw = wrap(cur_yaw)
        d = cur_xy - prev_xy
        f = np.concatenate([d, np.sin(0.5 * cur_yaw)[:, None], np.cos(0.5 * cur_yaw)[:, None]], 1) \
            if self.pose else d
        return ((f - self.mean) / self.std).astype(np.float32)

    def step(self, x, h, c):
        return self.sess.run(None, {"features": x, "h": h, "c": c})


GATE_POSES = 8


def jitter_correlation(xy):
    """Lag-one correlation of the changes of displacement of the last GATE_POSES positions."""
    p = np.asarray(xy[-GATE_POSES:], np.float64)
    if len(p) < 4:
        return None
    a = np.diff(p, 2, axis=0)
    power = float((a * a).sum())
    return float((a[1:] * a[:-1]).sum()) / power if power >= 1e-12 else None


def wrap(a):
    """Angles to (-pi, pi]."""
    return np.pi - np.mod(np.pi - a, 2 * np.pi)


class Track:
    __slots__ = ("h", "c", "params", "prev", "last", "obs", "steps", "hist")

    def __init__(self, t, x, y, yaw):
        self.h = self.c = self.params = None
        self.prev = None                     # grid pose before `last`: (t, x, y, yaw)
        self.last = (t, x, y, yaw)           # latest grid pose
        self.obs = (t, x, y, yaw)            # latest raw observation
        self.steps = 1
        self.hist = [(x, y)]                 # the latest grid positions, oldest first

    def smooths(self, m):
        """Whether predictions from here add to the mean of the base window."""
        if m.base_window < 2:
            return False
        if m.base_gate is None:
            return True
        r = jitter_correlation(self.hist)
        return r is not None and r < m.base_gate


def grid_points(obs, g_last, t, x, y, yaw, dt):
    """Grid poses after grid time `g_last` up to the observation (t, x, y, yaw), interpolated from
    the previous observation `obs` (linear, yaw on the circle)."""
    out = []
    t0, x0, y0, a0 = obs
    g = g_last + dt
    while g <= t + 1e-9:
        s = (g - t0) / (t - t0)
        da = math.atan2(math.sin(yaw - a0), math.cos(yaw - a0))
        out.append((g, x0 + s * (x - x0), y0 + s * (y - y0), float(wrap(a0 + s * da))))
        g += dt
    return out


class Peer(rpc.PredictorServicer):
    def __init__(self, model):
        self.m = model

    # --- the model over a frame's tracks ---
    def feed(self, jobs):
        """jobs: [(track, [grid poses])]; one batched call per step across tracks."""
        m = self.m
        longest = max((len(p) for _, p in jobs), default=0)
        for s in range(longest):
            # A track's first min_history - 1 poses only give the context of its first feature
            # (as in training and tpose-server): they are recorded, not fed.
            act = []
            for tr, ps in ((tr, ps) for tr, ps in jobs if s < len(ps)):
                if tr.steps < m.min_history - 1:
                    tr.prev, tr.last = tr.last, ps[s]
                    tr.steps += 1
                    tr.hist.append(ps[s][1:3])
                else:
                    act.append((tr, ps[s]))
            if not act:
                continue
            h = np.stack([tr.h if tr.h is not None else np.zeros((m.layers, m.hidden), np.float32)
                          for tr, _ in act], 1)
            c = np.stack([tr.c if tr.c is not None else np.zeros((m.layers, m.hidden), np.float32)
                          for tr, _ in act], 1)
            prev = np.array([tr.last[1:3] for tr, _ in act])
            cur = np.array([p[1:3] for _, p in act])
            yaw = np.array([p[3] for _, p in act])
            params, h, c = m.step(m.features(prev, cur, yaw), h, c)
            for i, (tr, p) in enumerate(act):
                tr.h, tr.c, tr.params = h[:, i].copy(), c[:, i].copy(), params[i].copy()
                tr.prev, tr.last = tr.last, p
                tr.steps += 1
                tr.hist.append(p[1:3])
                del tr.hist[:-max(GATE_POSES, m.base_window + 1)]

    def rollout(self, tracks, horizon, k, mean_mode, seed):
        """Per track: (steps [H] of (t, x, y, yaw, cxx, cxy, cyy, spread))."""
        m = self.m
        n = len(tracks) * k
        rng = np.random.default_rng(seed)
        rep = lambda a: np.repeat(a, k, axis=0)  # noqa: E731
        params = rep(np.stack([t.params for t in tracks]))
        h = np.repeat(np.stack([t.h for t in tracks], 1), k, axis=1)
        c = np.repeat(np.stack([t.c for t in tracks], 1), k, axis=1)
        cur = rep(np.array([t.last[1:3] for t in tracks]))
        prev = rep(np.array([t.prev[1:3] for t in tracks]))
        # The last K + 1 positions of each row, right-aligned, for the base of each step.
        kb = m.base_window
        win = np.zeros((len(tracks), kb + 1, 2))
        have = np.array([min(len(t.hist), kb + 1) for t in tracks])
        for i, t in enumerate(tracks):
            win[i, kb + 1 - have[i]:] = t.hist[-have[i]:]
        win, have = rep(win), rep(have)
        smooth = rep(np.array([t.smooths(m) for t in tracks]))
        rows = np.arange(n)
        yaw = rep(np.array([t.last[3] for t in tracks]))
        t0 = np.array([t.last[0] for t in tracks])
        xs = np.empty((horizon, n, 2))
        yaws = np.empty((horizon, n))
        acc = np.zeros((n, 3))
        accs = np.empty((horizon, n, 3))
        for step in range(horizon):
            p = params.astype(np.float64)
            sx, sy = p[:, 2] * m.sigma_scale, p[:, 3] * m.sigma_scale
            rho = np.clip(p[:, 4], -0.999, 0.999)
            acc += np.stack([sx * sx, rho * sx * sy, sy * sy], 1)
            accs[step] = acc
            back = np.where(smooth, np.minimum(kb, have - 1), 1)
            d = (win[:, -1] - win[rows, kb - back]) / back[:, None] + p[:, 0:2]
            if not mean_mode:
                z = rng.standard_normal((n, 2))
                d[:, 0] += sx * z[:, 0]
                d[:, 1] += rho * sy * z[:, 0] + sy * np.sqrt(1 - rho * rho) * z[:, 1]
            if m.pose:
                nyaw = wrap(yaw + 2 * np.arctan2(p[:, 5], p[:, 6]))
            else:
                nyaw = np.where(np.hypot(d[:, 0], d[:, 1]) >= 0.2 * m.dt,
                                np.arctan2(d[:, 1], d[:, 0]), yaw)
            nxt = cur + d
            xs[step], yaws[step] = nxt, nyaw
            win = np.concatenate([win[:, 1:], nxt[:, None]], 1)
            have = np.minimum(have + 1, kb + 1)
            if step + 1 < horizon:
                params, h, c = m.step(m.features(cur, nxt, nyaw), h, c)
            prev, cur, yaw = cur, nxt, nyaw
        xs = xs.reshape(horizon, len(tracks), k, 2)
        yaws = yaws.reshape(horizon, len(tracks), k)
        mean = xs.mean(2)
        dev = xs - mean[:, :, None, :]
        cov = np.einsum("htki,htkj->htij", dev, dev) / max(k - 1, 1)
        if mean_mode:  # one trajectory: the model's covariance accumulated along it
            a = accs.reshape(horizon, len(tracks), k, 3)[:, :, 0]
            cov = np.stack([a[..., 0], a[..., 1], a[..., 1], a[..., 2]], -1).reshape(
                horizon, len(tracks), 2, 2)
        s, co = np.sin(yaws).mean(2), np.cos(yaws).mean(2)
        r = np.clip(np.hypot(s, co), 1e-12, 1.0)
        spread = np.sqrt(-2 * np.log(r))
        ymean = np.arctan2(s, co)
        return [[(t0[i] + (j + 1) * m.dt, mean[j, i, 0], mean[j, i, 1], ymean[j, i],
                  cov[j, i, 0, 0], cov[j, i, 0, 1], cov[j, i, 1, 1], spread[j, i])
                 for j in range(horizon)] for i in range(len(tracks))]

    # --- one frame of a session ---
    def frame(self, tracks, req, opts):
        resp = pb.TrackResponse(frame_id=req.frame_id, stamp=req.stamp)
        for tid in req.ended_track_ids:
            tracks.pop(tid, None)
        jobs, ready = [], []
        for o in req.poses:
            r = resp.results.add(track_id=o.track_id)
            yaw = o.yaw if o.HasField("yaw") else None
            if not all(math.isfinite(v) for v in (o.x, o.y, req.stamp)) or \
                    (yaw is not None and not math.isfinite(yaw)):
                r.error.code, r.error.message = Code.CODE_INVALID_POSE, "not finite"
                continue
            tr = tracks.get(o.track_id)
            if tr is None:
                hist = [(p.t, p.x, p.y, p.yaw if p.HasField("yaw") else 0.0) for p in o.history]
                hist.append((req.stamp, o.x, o.y, yaw if yaw is not None else 0.0))
                if any(b[0] <= a[0] for a, b in zip(hist, hist[1:])):
                    r.error.code, r.error.message = Code.CODE_TIME_NOT_INCREASING, "history"
                    continue
                tr = Track(*hist[0])
                tracks[o.track_id] = tr
                pts, g_last = [], hist[0][0]
                for prev, p in zip(hist, hist[1:]):
                    new = grid_points(prev, g_last, *p, self.m.dt)
                    pts += new
                    g_last = new[-1][0] if new else g_last
                tr.obs = hist[-1]
                jobs.append((tr, pts))
            else:
                if req.stamp <= tr.obs[0]:
                    r.error.code, r.error.message = Code.CODE_TIME_NOT_INCREASING, "time backwards"
                    continue
                if yaw is None:
                    yaw = math.atan2(o.y - tr.obs[2], o.x - tr.obs[1])
                pts = grid_points(tr.obs, tr.last[0], req.stamp, o.x, o.y, yaw, self.m.dt)
                tr.obs = (req.stamp, o.x, o.y, yaw)
                jobs.append((tr, pts))
            ready.append((r, tr))
        self.feed([j for j in jobs if j[1]])
        warm = [(r, tr) for r, tr in ready
                if tr.params is not None and tr.steps >= self.m.min_history]
        for r, tr in ready:
            if tr.params is None or tr.steps < self.m.min_history:
                r.error.code = Code.CODE_WARMING_UP
                r.error.message = f"needs {self.m.min_history} grid steps"
        if warm:
            pred = self.rollout([tr for _, tr in warm], opts["horizon"], opts["k"],
                                opts["mean"], opts["seed"])
            for (r, tr), steps in zip(warm, pred):
                p = r.prediction
                p.model, p.dt, p.observed_steps = "default", self.m.dt, tr.steps
                dt_last = tr.last[0] - tr.prev[0]
                speed = (math.hypot(tr.last[1] - tr.prev[1], tr.last[2] - tr.prev[2]) / dt_last
                         if dt_last > 0 else 0.0)
                smoothed = tr.smooths(self.m)
                for h, (t, x, y, a, cxx, cxy, cyy, sp) in enumerate(steps):
                    r1, r2 = self.m.radii(h, not opts["mean"], speed, smoothed)
                    p.steps.add(t=t, x=x, y=y, yaw=a, cov_xx=cxx, cov_xy=cxy, cov_yy=cyy,
                                yaw_spread=sp, region_radius_1sigma=r1, region_radius_2sigma=r2)
        return resp

    @staticmethod
    def options(o, base):
        out = dict(base)
        if o is None:
            return out
        if o.HasField("horizon_steps"):
            out["horizon"] = o.horizon_steps
        if o.HasField("samples"):
            out["k"] = o.samples
        if o.HasField("seed"):
            out["seed"] = o.seed
        if o.mode:
            out["mean"] = o.mode == pb.ROLLOUT_MODE_MEAN
        if out["mean"]:
            out["k"] = 1
        return out

    def Track(self, request_iterator, context):
        tracks = {}
        opts = {"horizon": 12, "k": 20, "seed": 0, "mean": False}
        first = True
        for req in request_iterator:
            o = self.options(req.options if req.HasField("options") else None, opts)
            if first:
                opts, first = o, False
            yield self.frame(tracks, req, o)

    def Predict(self, request, context):
        if not request.history:
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, "history is empty")
        last = request.history[-1]
        req = pb.TrackRequest(stamp=last.t)
        ob = req.poses.add(track_id=request.track_id, x=last.x, y=last.y)
        if last.HasField("yaw"):
            ob.yaw = last.yaw
        ob.history.extend(request.history[:-1])
        o = self.options(request.options if request.HasField("options") else None,
                         {"horizon": 12, "k": 20, "seed": 0, "mean": False})
        r = self.frame({}, req, o).results[0]
        if r.HasField("error"):
            context.abort(grpc.StatusCode.INVALID_ARGUMENT, r.error.message)
        return pb.PredictResponse(prediction=r.prediction)

    def GetModelInfo(self, request, context):
        m = self.m
        info = pb.ModelInfo(name="default", dt=m.dt, variant="pose" if m.pose else "2d",
                            position_mode="relative", max_horizon_steps=50,
                            layers=m.layers, hidden=m.hidden, sigma_scale=m.sigma_scale)
        return pb.GetModelInfoResponse(models=[info], default_model="default",
                                       replica="python-peer")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("model")
    ap.add_argument("addr")
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1,
                    help="onnxruntime intra-op threads (default: every core)")
    ap.add_argument("--workers", type=int, default=64, help="gRPC worker threads (streams)")
    a = ap.parse_args()
    server = grpc.server(futures.ThreadPoolExecutor(max_workers=a.workers),
                         options=[("grpc.max_receive_message_length", 16 << 20)])
    rpc.add_PredictorServicer_to_server(Peer(Model(a.model, a.threads)), server)
    server.add_insecure_port(a.addr)
    server.start()
    print("ready", flush=True)
    server.wait_for_termination()


if __name__ == "__main__":
    main()
