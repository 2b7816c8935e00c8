#!/usr/bin/env python3
"""Headroom probe (models/README.md, "Also tried"): predictors of another family than the LSTM on the cross-scene validation.
Each window (8 observed, 12 future at 0.4 s) is put in a frame at its last observed pose with the
gated base displacement (mean of the last 6 displacements if the lag-one correlation of the
changes of displacement over the last 8 poses is below -0.05, else the last one) along +x; the
future's offset from the base's straight line is then learned from the training scenes' windows
(mirror images added) by k nearest neighbours and by an MLP, and scored on the held-out scene.

    pip install numpy scikit-learn; models/probe-direct.py FOLD [inscene]

FOLD's training scenes without its cross-scene validation scene (biwi_hotel; crowds_zara02 for the
hotel fold, as models/ablation-cross-scene.sh) train; that scene is scored, or with `inscene` the
other training scenes' own val/ halves. No test scene is read."""
import collections, glob, os, sys
import numpy as np
from sklearn.neighbors import KNeighborsRegressor
from sklearn.neural_network import MLPRegressor
from sklearn.preprocessing import StandardScaler

OBS, PRED = 8, 12

def windows(paths):
    out = []
    for path in paths:
        tr = collections.defaultdict(list)
        for line in open(path):
            f, p, x, y = line.split()
            tr[p].append((float(f), float(x), float(y)))
        for t in tr.values():
            t.sort()
            run = [t[0]]
            for r in t[1:] + [(None, 0, 0)]:
                if r[0] is not None and abs(r[0] - run[-1][0] - 10) < 0.5:
                    run.append(r); continue
                a = np.array([[x, y] for _, x, y in run])
                for i in range(len(a) - OBS - PRED + 1):
                    out.append(a[i:i + OBS + PRED])
                run = [r]
    return np.array(out)

def gated_base(obs, window=6, gate=-0.05):
    p = obs[-8:]
    ch = p[2:] - 2 * p[1:-1] + p[:-2]
    power = (ch ** 2).sum()
    smooth = power >= 1e-12 and (ch[1:] * ch[:-1]).sum() / power < gate
    k = window if smooth else 1
    return (obs[-1] - obs[-1 - k]) / k

def frame(w):
    obs = w[:OBS]
    b = gated_base(obs)
    ang = np.arctan2(b[1], b[0]) if np.hypot(*b) > 1e-6 else 0.0
    c, s = np.cos(-ang), np.sin(-ang)
    R = np.array([[c, -s], [s, c]])
    rel = (w - obs[-1]) @ R.T
    base = np.array([np.hypot(*b), 0.0])
    line = np.outer(np.arange(1, PRED + 1), base)
    return rel[:OBS - 1].ravel(), (rel[OBS:] - line).ravel(), line, R, obs[-1]

def prep(ws, mirror):
    X, Y = [], []
    for w in ws:
        x, y, *_ = frame(w)
        X.append(x); Y.append(y)
        if mirror:
            X.append((x.reshape(-1, 2) * [1, -1]).ravel()); Y.append((y.reshape(-1, 2) * [1, -1]).ravel())
    return np.array(X), np.array(Y)

def score(ws, resid):
    ade, fde = [], []
    for w, r in zip(ws, resid):
        _, _, line, R, o = frame(w)
        pred = (line + r.reshape(-1, 2)) @ R + o
        d = np.hypot(*(pred - w[OBS:]).T)
        ade.append(d.mean()); fde.append(d[-1])
    return np.mean(ade), np.mean(fde)

D = os.environ.get("TPOSE_DATA", "../shared/data") + "/eth-ucy"
fold = sys.argv[1]
held = "crowds_zara02" if fold == "hotel" else "biwi_hotel"
train = [p for p in sorted(glob.glob(f"{D}/{fold}/train/*.txt")) if not os.path.basename(p).startswith(held)]
val = [f"{D}/{fold}/train/{held}_train.txt", f"{D}/{fold}/val/{held}_val.txt"]
if len(sys.argv) > 2 and sys.argv[2] == "inscene":
    # The training scenes' own validation halves: what the same models gain where they learned.
    val = [p for p in sorted(glob.glob(f"{D}/{fold}/val/*.txt")) if not os.path.basename(p).startswith(held)]
    held = "their own val/ split"
tw, vw = windows(train), windows(val)
X, Y = prep(tw, True)
Xv, _ = prep(vw, False)
sc = StandardScaler().fit(X)
cvpred = []
for w in vw:
    d = w[OBS - 1] - w[OBS - 2]
    cvpred.append(np.hypot(*(w[OBS - 1] + np.outer(np.arange(1, PRED + 1), d) - w[OBS:]).T))
cvpred = np.array(cvpred)
print(f"{fold}: {len(tw)} training windows, {len(vw)} on {held}")
print(f"  cv          ADE {cvpred.mean():.4f} FDE {cvpred[:, -1].mean():.4f}")
print(f"  gated base  ADE %.4f FDE %.4f" % score(vw, np.zeros((len(vw), 2 * PRED))))
for k in (16, 64, 256):
    knn = KNeighborsRegressor(n_neighbors=k, weights="distance").fit(sc.transform(X), Y)
    print(f"  knn{k:<4}     ADE %.4f FDE %.4f" % score(vw, knn.predict(sc.transform(Xv))))
for h in ((64,), (128, 128)):
    m = MLPRegressor(hidden_layer_sizes=h, alpha=1e-3, max_iter=200, early_stopping=True, random_state=0).fit(sc.transform(X), Y)
    print(f"  mlp{h}  ADE %.4f FDE %.4f" % score(vw, m.predict(sc.transform(Xv))))
