"""The choice and the report of models/cross-site.sh (leave one data set out).

Usage: cross_site_report.py choose OUT CONFIG…        prints the configuration chosen on val
       cross_site_report.py report OUT RES CHOSEN CONFIG…   writes RES/results.md
"""
import json
import os
import sys

SITES = ["eth-ucy", "atc", "lcas"]
NOMINAL = (39.3, 86.5)
MARGIN = 0.03  # the target: ADE at least 3 % better than the better baseline


def load(out, name):
    with open(os.path.join(out, name + ".json")) as f:
        return json.load(f)


def metrics(r):
    """(windows, ADE, FDE, best-of-K ADE, best-of-K FDE, in 1σ %, in 2σ %) of an eval report or
    of the ETH/UCY benchmark's scene average."""
    if "average" in r:
        a = r["average"]
        windows = sum(s["windows"] for s in r["scenes"])
        c1, c2 = a.get("coverage_1sigma"), a.get("coverage_2sigma")
    else:
        a = r
        windows = r["windows"]
        c1 = (r.get("coverage_1sigma") or {}).get("all")
        c2 = (r.get("coverage_2sigma") or {}).get("all")
    b = a.get("best_of_k") or {}
    pct = lambda c: None if c is None else 100 * c
    return windows, a["ade"], a["fde"], b.get("ade"), b.get("fde"), pct(c1), pct(c2)


def baseline(out, part, site):
    return min(metrics(load(out, f"{part}-{site}-{p}"))[1] for p in ("cv", "gated"))


def val_ratios(out, config):
    return [metrics(load(out, f"val-{s}-loo-{config}"))[1] / baseline(out, "val", s) for s in SITES]


def choose(out, configs):
    return min(configs, key=lambda c: sum(val_ratios(out, c)) / len(SITES))


def cell(v, d=3):
    return "-" if v is None else f"{v:.{d}f}"


def row(name, m):
    _, ade, fde, bade, bfde, c1, c2 = m
    best = "-" if bade is None else f"{bade:.3f} / {bfde:.3f}"
    return f"| {name} | {ade:.3f} | {fde:.3f} | {best} | {cell(c1, 1)} | {cell(c2, 1)} |"


def seconds(out, name):
    j = load(out, name)
    return j["seconds"], j["seconds_per_epoch"], len(j["log"])


def report(out, res, chosen, configs):
    L = ["# Leave one data set out: ETH/UCY, ATC, L-CAS", ""]
    L += [
        "Made by `models/cross-site.sh` (the parts: `tpose_core::data::site`; ATC and L-CAS: the",
        "first 20 % of persons by the loaders' hash are test, the next 10 % val, the rest train;",
        "ETH/UCY: every scene's training and validation halves, and the five folds' test scenes,",
        "scored as the standard benchmark, the mean over the scenes). Every set is loaded at 0.4 s",
        "and scored 8 → 12 (3.2 s observed, 4.8 s predicted); ATC's 1 Hz tracks are interpolated",
        "onto that grid. Best-of-20 and the shares inside the fitted 1σ / 2σ regions (nominal",
        "39.3 % / 86.5 %) are of 20 samples per window.",
        "",
    ]
    names = {
        "cv": "constant velocity",
        "gated": "gated baseline (cv6@-0.05, the default's base alone)",
        "default": "default-eth-ucy.onnx (the default before, ETH/UCY only)",
        "loo": f"leave-one-out model ({chosen})",
        "own": "the data set's own model",
        "generalist": "generalist (all three training parts; now default.onnx)",
    }
    targets = []
    for s in SITES:
        ms = {p: metrics(load(out, f"test-{s}-{p}")) for p in names}
        L += [f"## Held out: {s} (test part, {ms['cv'][0]} windows)", ""]
        L += ["| predictor | ADE | FDE | best-of-20 ADE / FDE | in 1σ % | in 2σ % |", "|---|---|---|---|---|---|"]
        for p, n in names.items():
            if s == "eth-ucy" and p in ("default", "generalist"):
                n += " †"
            if s == "eth-ucy" and p == "own":
                n = "the fold models (each trained without its test scene)"
            L.append(row(n, ms[p]))
        if s == "eth-ucy":
            L += ["", "† trained on the other halves of these scenes (ETH/UCY's training halves overlap the test scenes in time): not held out."]
        L.append("")
        base = min(ms["cv"][1], ms["gated"][1])
        gain = 1 - ms["loo"][1] / base
        c1, c2 = ms["loo"][5], ms["loo"][6]
        targets.append((s, ms["loo"][1], base, gain, c1, c2))
    L += ["## Targets (the leave-one-out model on each held-out test part)", ""]
    L += ["| held out | LOO ADE | better baseline | ADE gain | ≥ 3 %? | in 1σ % | in 2σ % | within ±5 pts? |", "|---|---|---|---|---|---|---|---|"]
    for s, ade, base, gain, c1, c2 in targets:
        cov_ok = c1 is not None and abs(c1 - NOMINAL[0]) <= 5 and abs(c2 - NOMINAL[1]) <= 5
        L.append(
            f"| {s} | {ade:.3f} | {base:.3f} | {100 * gain:+.1f} % | {'yes' if gain >= MARGIN else 'no'} "
            f"| {cell(c1, 1)} | {cell(c2, 1)} | {'yes' if cov_ok else 'no'} |"
        )
    L.append("")
    L += ["## The configuration, chosen on the held-out sets' val parts", ""]
    L += ["ADE of each leave-one-out model on its held-out set's val part, as a ratio to the better of constant velocity and the gated baseline there (lower is better); the chosen one has the lowest mean.", ""]
    L += ["| configuration | " + " | ".join(SITES) + " | mean |", "|---|" + "---|" * (len(SITES) + 1)]
    for c in configs:
        r = val_ratios(out, c)
        mark = " (chosen)" if c == chosen else ""
        L.append(f"| {c}{mark} | " + " | ".join(f"{x:.3f}" for x in r) + f" | {sum(r) / len(r):.3f} |")
    L += ["", "| val part | better baseline ADE | " + " | ".join(f"LOO {c}" for c in configs) + " |", "|---|---|" + "---|" * len(configs)]
    for s in SITES:
        L.append(f"| {s} | {baseline(out, 'val', s):.3f} | " + " | ".join(f"{metrics(load(out, f'val-{s}-loo-{c}'))[1]:.3f}" for c in configs) + " |")
    L.append("")
    L += ["## Generalist against the ETH/UCY-only default on the val parts", ""]
    L += ["| val part | predictor | ADE | FDE | best-of-20 ADE / FDE | in 1σ % | in 2σ % |", "|---|---|---|---|---|---|---|"]
    mean = {"default": [], "generalist": []}
    for s in SITES:
        b = baseline(out, "val", s)
        for p in ("default", "generalist"):
            m = metrics(load(out, f"val-{s}-{p}"))
            mean[p].append(m[1] / b)
            L.append(f"| {s} | {p} | " + row("", m)[len("|  | "):])
    md, mg = (sum(v) / len(v) for v in (mean["default"], mean["generalist"]))
    L += ["", f"Mean ratio of ADE to the better baseline over the three val parts: default-eth-ucy {md:.3f}, generalist {mg:.3f}.", ""]
    L += ["## What ATC's 1 Hz does: ETH/UCY's test scenes as a 1 Hz tracker sees them", ""]
    L += ["Every track resampled to 1 s, then interpolated onto 0.4 s (`eval --coarsen 1`), as ATC's tracks enter a 0.4 s model; the truth is interpolated the same way.", ""]
    L += ["| predictor | ADE at 2.5 Hz | ADE from 1 Hz | FDE at 2.5 Hz | FDE from 1 Hz | in 2σ % at 2.5 Hz | from 1 Hz |", "|---|---|---|---|---|---|---|"]
    for p, n in (("cv", "constant velocity"), ("gated", "gated baseline"), ("loo", "leave-one-out model"), ("own", "fold models")):
        a, c = metrics(load(out, f"test-eth-ucy-{p}")), metrics(load(out, f"coarse-eth-ucy-{p}"))
        L.append(f"| {n} | {a[1]:.3f} | {c[1]:.3f} | {a[2]:.3f} | {c[2]:.3f} | {cell(a[6], 1)} | {cell(c[6], 1)} |")
    L.append("")
    L += ["## Training cost", ""]
    L += ["| model | epochs run | s per epoch | s in all |", "|---|---|---|---|"]
    trained = [f"loo-{s}-{c}" for c in configs for s in SITES] + ["generalist", "own-atc", "own-lcas"]
    for n in trained:
        t, e, k = seconds(out, n)
        L.append(f"| {n} | {k} | {e:.1f} | {t:.0f} |")
    L.append("")
    with open(os.path.join(res, "results.md"), "w") as f:
        f.write("\n".join(L))


if __name__ == "__main__":
    cmd = sys.argv[1]
    if cmd == "choose":
        print(choose(sys.argv[2], sys.argv[3:]))
    elif cmd == "report":
        report(sys.argv[2], sys.argv[3], sys.argv[4], sys.argv[5:])
    else:
        sys.exit(__doc__)
