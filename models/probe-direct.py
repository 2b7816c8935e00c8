#!/usr/bin/env python3
"""Headroom probe (models/EXPERIMENTS.md, "Also tried"): predictors of another family than the LSTM
on the cross-scene validation. Each window (8 observed, 12 future at 0.4 s) is put in a frame at
its last observed pose with the gated base displacement (mean of the last 6 displacements if the
lag-one correlation of the changes of displacement over the last 8 poses is below -0.05, else
the last one) along +x; the future's offset from the base's straight line is then learned from
the training scenes' windows (mirror images added) by k nearest neighbours and by MLPs, and
scored on the held-out scene.

    pip install numpy scikit-learn
    models/probe-direct.py FOLD [--inscene] [--neighbours N]

FOLD's training scenes without its cross-scene validation scene (biwi_hotel; crowds_zara02 for
the hotel fold, as models/ablation-cross-scene.sh) train; that scene is scored, or with
--inscene the other training scenes' own val/ halves. --neighbours N adds, beside the same
predictors without them, the N nearest other people at the last observed step (their offset and
velocity relative to the person, in the window's frame, and a presence flag). No test scene is
read."""
import argparse
import collections
import glob
import os

import numpy as np
from sklearn.neighbors import KNeighborsRegressor
from sklearn.neural_network import MLPRegressor
from sklearn.preprocessing import StandardScaler

OBS, PRED = 8, 12


def windows(paths):
    """Every window of consecutive steps, with the other people at its last observed step as
    (position, displacement over the step before) pairs."""
    out, ctx = [], []
    for path in paths:
        tracks, frames = collections.defaultdict(list), collections.defaultdict(dict)
        for line in open(path):
            f, p, x, y = line.split()
            tracks[p].append((float(f), float(x), float(y)))
            frames[float(f)][p] = np.array([float(x), float(y)])
        for pid, t in tracks.items():
            t.sort()
            run = [t[0]]
            for r in t[1:] + [(None, 0, 0)]:
                if r[0] is not None and abs(r[0] - run[-1][0] - 10) < 0.5:
                    run.append(r)
                    continue
                a = np.array([[x, y] for _, x, y in run])
                for i in range(len(a) - OBS - PRED + 1):
                    out.append(a[i:i + OBS + PRED])
                    f = run[i + OBS - 1][0]
                    now, before = frames[f], frames.get(f - 10, {})
                    ctx.append([(now[q], now[q] - before[q]) for q in now if q != pid and q in before])
                run = [r]
    return np.array(out), ctx


def gated_base(obs, window=6, gate=-0.05):
    p = obs[-8:]
    ch = p[2:] - 2 * p[1:-1] + p[:-2]
    power = (ch ** 2).sum()
    smooth = power >= 1e-12 and (ch[1:] * ch[:-1]).sum() / power < gate
    k = window if smooth else 1
    return (obs[-1] - obs[-1 - k]) / k


def frame(w):
    """The window in its own frame: observed offsets, the future's offset from the base's
    line, that line, the rotation and the origin."""
    obs = w[:OBS]
    b = gated_base(obs)
    ang = np.arctan2(b[1], b[0]) if np.hypot(*b) > 1e-6 else 0.0
    c, s = np.cos(-ang), np.sin(-ang)
    rot = np.array([[c, -s], [s, c]])
    rel = (w - obs[-1]) @ rot.T
    line = np.outer(np.arange(1, PRED + 1), [np.hypot(*b), 0.0])
    return rel[:OBS - 1].ravel(), (rel[OBS:] - line).ravel(), line, rot, obs[-1]


def neighbours(w, nb, n):
    _, _, _, rot, origin = frame(w)
    own = w[OBS - 1] - w[OBS - 2]
    near = sorted(((rot @ (pos - origin), rot @ (vel - own)) for pos, vel in nb), key=lambda z: np.hypot(*z[0]))
    row = []
    for k in range(n):
        row += [*near[k][0], *near[k][1], 1.0] if k < len(near) else [0.0] * 5
    return np.array(row)


def features(ws, ctx, n, mirror):
    flip = np.r_[np.tile([1, -1], OBS - 1), np.tile([1, -1, 1, -1, 1], n)]
    X, Y = [], []
    for w, nb in zip(ws, ctx):
        x, y, *_ = frame(w)
        x = np.r_[x, neighbours(w, nb, n)] if n else x
        X.append(x)
        Y.append(y)
        if mirror:
            X.append(x * flip[:len(x)])
            Y.append(y * np.tile([1, -1], PRED))
    return np.array(X), np.array(Y)


def score(ws, resid):
    ade, fde = [], []
    for w, r in zip(ws, resid):
        _, _, line, rot, origin = frame(w)
        d = np.hypot(*((line + r.reshape(-1, 2)) @ rot + origin - w[OBS:]).T)
        ade.append(d.mean())
        fde.append(d[-1])
    return f"ADE {np.mean(ade):.4f} FDE {np.mean(fde):.4f}"


def fitted(model, X, Y, Xv):
    sc = StandardScaler().fit(X)
    return model.fit(sc.transform(X), Y).predict(sc.transform(Xv))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("fold", choices=["eth", "hotel", "univ", "zara1", "zara2"])
    ap.add_argument("--inscene", action="store_true")
    ap.add_argument("--neighbours", type=int, default=0)
    a = ap.parse_args()
    data = os.environ.get("TPOSE_DATA", "../shared/data") + "/eth-ucy"
    held = "crowds_zara02" if a.fold == "hotel" else "biwi_hotel"
    train = [p for p in sorted(glob.glob(f"{data}/{a.fold}/train/*.txt")) if not os.path.basename(p).startswith(held)]
    val = [f"{data}/{a.fold}/train/{held}_train.txt", f"{data}/{a.fold}/val/{held}_val.txt"]
    where = held
    if a.inscene:
        # The training scenes' own validation halves: what the same models gain where they learned.
        val = [p for p in sorted(glob.glob(f"{data}/{a.fold}/val/*.txt")) if not os.path.basename(p).startswith(held)]
        where = "their own val/ split"
    tw, tc = windows(train)
    vw, vc = windows(val)
    X, Y = features(tw, tc, a.neighbours, True)
    Xv, _ = features(vw, vc, a.neighbours, False)
    solo = 2 * (OBS - 1)
    print(f"{a.fold}: {len(tw)} training windows, {len(vw)} on {where}")
    cv = np.array([np.hypot(*(w[OBS - 1] + np.outer(np.arange(1, PRED + 1), w[OBS - 1] - w[OBS - 2]) - w[OBS:]).T) for w in vw])
    print(f"  cv              ADE {cv.mean():.4f} FDE {cv[:, -1].mean():.4f}")
    print(f"  gated base      {score(vw, np.zeros((len(vw), 2 * PRED)))}")
    if not a.neighbours:
        for k in (16, 64, 256):
            print(f"  knn{k:<12} {score(vw, fitted(KNeighborsRegressor(n_neighbors=k, weights='distance'), X, Y, Xv))}")
        for h in ((64,), (128, 128)):
            m = MLPRegressor(hidden_layer_sizes=h, alpha=1e-3, max_iter=200, early_stopping=True, random_state=0)
            print(f"  mlp{str(h):<12} {score(vw, fitted(m, X, Y, Xv))}")
        return
    for name, cols in (("alone", slice(0, solo)), (f"+{a.neighbours} people", slice(None))):
        knn = KNeighborsRegressor(n_neighbors=256, weights="distance")
        print(f"  knn256 {name:<10} {score(vw, fitted(knn, X[:, cols], Y, Xv[:, cols]))}")
        m = MLPRegressor(hidden_layer_sizes=(128, 128), alpha=1e-2, max_iter=200, early_stopping=True, random_state=0)
        print(f"  mlp128x2 {name:<8} {score(vw, fitted(m, X[:, cols], Y, Xv[:, cols]))}")


if __name__ == "__main__":
    main()
