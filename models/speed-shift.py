#!/usr/bin/env python3
"""A faster-looking copy of an ETH/UCY file, for validation only (models/EXPERIMENTS.md, "Also tried").

    models/speed-shift.py IN OUT FACTOR

Each person's track is sampled again every FACTOR of its 10-frame steps (linear interpolation
between recorded rows; an integer FACTOR takes recorded rows only), so that people cover FACTOR
times the distance per step, as in biwi_eth, whose "0.4 s" steps span about 0.67 s
(`$TPOSE_DATA/eth-ucy/README.md`). Every phase of the new grid is kept, each under its own person
id (id + 100000 × phase), so no row is wasted. The output is a derived file: write it outside
$TPOSE_DATA."""
import collections
import math
import sys

src, dst, factor = sys.argv[1], sys.argv[2], float(sys.argv[3])
tracks = collections.defaultdict(list)
for line in open(src):
    f, p, x, y = line.split()
    tracks[float(p)].append((float(f), float(x), float(y)))
f0 = min(r[0] for t in tracks.values() for r in t)
step = 10 * factor
rows = []
for p, t in tracks.items():
    t.sort()
    # Runs of consecutive rows: no interpolation across a missing step.
    runs, run = [], [t[0]]
    for r in t[1:]:
        if r[0] - run[-1][0] > 10.5:
            runs.append(run)
            run = [r]
        else:
            run.append(r)
    runs.append(run)
    for phase in range(math.ceil(factor)):
        for ri, run in enumerate(runs):
            pid = p + 100000 * phase + 1000000 * ri
            origin = f0 + 10 * phase
            j = math.ceil((run[0][0] - origin) / step - 1e-9)
            k = 0
            while (g := origin + j * step) <= run[-1][0] + 1e-9:
                while k + 1 < len(run) and run[k + 1][0] <= g + 1e-9:
                    k += 1
                a = run[k]
                b = run[k + 1] if k + 1 < len(run) else a
                w = 0.0 if b is a else (g - a[0]) / (b[0] - a[0])
                rows.append((10 * j, pid, a[1] + w * (b[1] - a[1]), a[2] + w * (b[2] - a[2])))
                j += 1
rows.sort()
with open(dst, "w") as out:
    for f, p, x, y in rows:
        out.write(f"{f:.1f}\t{p:.1f}\t{x:.4f}\t{y:.4f}\n")
