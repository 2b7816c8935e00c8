"""Writes models/site/results.md and learning-curve.svg from what models/site-adapt.sh measured.

Usage: site_report.py OUT SITE   (OUT: site-adapt.sh's output folder)
"""
import json
import os
import re
import sys

STEPS = [0, 2, 4, 6, 8, 11]  # 0.4, 1.2, 2.0, 2.8, 3.6, 4.8 s


def load(path):
    with open(path) as f:
        return json.load(f)


def cov(r, key):
    c = r.get(key)
    return "-" if not c else f"{100 * c['all']:.1f}"


def realized(path):
    """{(version, horizon): (model mean, cv mean, count)} from a metrics dump."""
    sums = {}
    with open(path) as f:
        for line in f:
            m = re.match(r'tpose_realized_error(_cv)?_m_(sum|count)\{horizon="([^"]+)",model="[^"]+",version="([^"]+)"\} (\S+)', line)
            if m:
                cv, kind, h, v, x = m.groups()
                sums.setdefault((v, h), {})[(bool(cv), kind)] = float(x)
    out = {}
    for k, d in sums.items():
        n = d.get((False, "count"), 0)
        if n:
            out[k] = (d[(False, "sum")] / n, d[(True, "sum")] / d[(True, "count")], int(n))
    return out


def main():
    out, site = sys.argv[1], sys.argv[2]
    rows = [("constant velocity", "cv"), ("default (ETH/UCY)", "default"),
            ("the job's candidate (atc-adapted)", "finetuned"), ("from scratch on the log", "scratch")]
    lines = ["| predictor | " + " | ".join(f"{0.4 * (k + 1):.1f} s" for k in STEPS)
             + " | ADE | FDE | in 1σ % | in 2σ % |", "|---" * (len(STEPS) + 5) + "|"]
    evals = {}
    for name, key in rows:
        r = load(os.path.join(out, f"eval-{key}.json"))
        evals[key] = r
        cells = [f"{r['per_step_ade'][k]:.3f}" for k in STEPS]
        lines.append(f"| {name} | " + " | ".join(cells)
                     + f" | {r['ade']:.3f} | {r['fde']:.3f} | {cov(r, 'coverage_1sigma')} | {cov(r, 'coverage_2sigma')} |")
    windows = evals["cv"]["windows"]
    curve = []
    for h, key in [(1, "finetuned-1h"), (2, "finetuned-2h"), (4, "finetuned-4h"), (None, "finetuned")]:
        r = load(os.path.join(out, f"eval-{key}.json"))
        curve.append((h, r["ade"], r["fde"]))
    replay = [json.loads(l) for l in open(os.path.join(out, "replay.jsonl"))]
    promote = [json.loads(l) for l in open(os.path.join(out, "replay-promote.jsonl"))]
    verdicts = {h: load(os.path.join(out, f"verdict{'' if h is None else f'-{h}h'}.json")) for h in (1, 2, 4, None)}
    verdict = verdicts[None]
    compares = {"adapt (the job's candidate)": verdict["site"],
                "scratch": load(os.path.join(out, "compare-scratch.json"))}
    hours = len(replay)
    text = ["# ATC site adaptation: results of `models/site-adapt.sh` (one turn of `tpose-train adapt`)", "",
            f"Replayed: {hours} ATC hours, {sum(r['frames'] for r in replay)} frames, "
            f"{sum(r['poses'] for r in replay)} poses, {sum(r['errors'] for r in replay)} errors; "
            "the persons held out (a fifth, by the loaders' hash) not replayed.", "",
            f"**Held-out ATC persons** (`tpose-train eval --data $TPOSE_DATA/atc --format atc --dt 0.4 "
            f"--val-fraction 0.2 --part val --obs 8 --pred 12`, {windows} windows; each column is "
            "the error at that lead time; coverage with 20 samples):", ""]
    text += lines
    text += ["", "**Compare** on the log's most recent 20 % (never trained on), against the serving default:", "",
             "| candidate | windows | current ADE | candidate ADE | gain | calibration error (pts) current / candidate | verdict |",
             "|---|---|---|---|---|---|---|"]
    for m, c in compares.items():
        text.append(f"| {m} | {c['windows']} | {c['current']['ade']:.3f} | {c['candidate']['ade']:.3f} | "
                    f"{100 * c['ade_gain']:.1f} % | {c['current']['calibration_error_points']:.1f} / "
                    f"{c['candidate']['calibration_error_points']:.1f} | {'replace' if c['replace'] else 'keep'} |")
    old = verdict["old_sites"]
    text += ["", f"**The job's gates** (`tpose-train adapt`, {verdict['log_tracks']} logged tracks, "
             f"{verdict['rehearsed_tracks']} of the served model's own rehearsed): the log's recent 20 % above; "
             f"its own validation parts ({old['data']}): ADE {old['candidate_ade']:.3f} against the served "
             f"{old['served_ade']:.3f} m (at most {100 * old['forget_margin']:.0f} % worse allowed). "
             f"Verdict: {'passed' if verdict['passed'] else 'rejected'}; per hours of log: "
             + ", ".join(f"{h} h {'passed' if verdicts[h]['passed'] else 'rejected'}" for h in (1, 2, 4)) + "."]
    text += ["", "**Learning curve** (the job on the log's first H hours; held-out persons): "
             + ", ".join(f"{'all' if h is None else h} h: ADE {a:.3f} FDE {f:.3f}" for h, a, f in curve), "",
             "![learning curve](learning-curve.svg)", "",
             "**Promotion under an open stream**: versions the stream answered with: "
             + ", ".join(", ".join(p["versions"]) for p in promote)
             + f" ({sum(p['errors'] for p in promote)} errors).", "",
             "**Live accuracy** (the server's own `tpose_realized_error_m` against `_cv_m`, mean m, by version "
             "and horizon, after the promotion):", "", "| version | horizon | model | constant velocity | scored |",
             "|---|---|---|---|---|"]
    for (v, h), (m, c, n) in sorted(realized(os.path.join(out, "metrics-after.txt")).items()):
        text.append(f"| {v} | {h} s | {m:.3f} | {c:.3f} | {n} |")
    with open(os.path.join(site, "results.md"), "w") as f:
        f.write("\n".join(text) + "\n")
    # The picture: ADE and FDE against hours, beside the default and constant velocity.
    w, hgt, pad = 480, 300, 50
    xs = [1, 2, 4, hours]
    vals = [a for _, a, _ in curve] + [f for _, _, f in curve] + [evals["default"]["ade"], evals["cv"]["ade"],
                                                                  evals["default"]["fde"], evals["cv"]["fde"]]
    lo, hi = 0.0, max(vals) * 1.1
    import math
    X = lambda x: pad + (w - 2 * pad) * math.log(x) / math.log(max(xs))
    Y = lambda y: hgt - pad - (hgt - 2 * pad) * (y - lo) / (hi - lo)
    svg = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{hgt}" font-family="sans-serif" font-size="11">',
           f'<rect width="{w}" height="{hgt}" fill="white"/>',
           f'<line x1="{pad}" y1="{hgt - pad}" x2="{w - pad}" y2="{hgt - pad}" stroke="black"/>',
           f'<line x1="{pad}" y1="{pad}" x2="{pad}" y2="{hgt - pad}" stroke="black"/>',
           f'<text x="{w / 2 - 60}" y="{hgt - 12}">hours of logged data</text>',
           f'<text x="8" y="{pad - 10}">error on held-out ATC persons (m)</text>']
    for x in xs:
        svg.append(f'<text x="{X(x) - 4}" y="{hgt - pad + 14}">{x}</text>')
    for t in range(0, 6):
        y = hi * t / 5
        svg.append(f'<text x="{pad - 32}" y="{Y(y) + 4}">{y:.2f}</text>')
    for col, idx, label in [("#1f77b4", 1, "ADE adapted"), ("#d62728", 2, "FDE adapted")]:
        pts = " ".join(f"{X(x):.1f},{Y(c[idx]):.1f}" for x, c in zip(xs, curve))
        svg.append(f'<polyline points="{pts}" fill="none" stroke="{col}" stroke-width="2"/>')
        svg.append(f'<text x="{w - pad - 110}" y="{Y(curve[-1][idx]) - 6}" fill="{col}">{label}</text>')
    for key, dash in [("default", "6,3"), ("cv", "2,3")]:
        for metric, col in [("ade", "#1f77b4"), ("fde", "#d62728")]:
            y = Y(evals[key][metric])
            svg.append(f'<line x1="{pad}" y1="{y:.1f}" x2="{w - pad}" y2="{y:.1f}" stroke="{col}" stroke-dasharray="{dash}"/>')
        svg.append(f'<text x="{pad + 4}" y="{Y(evals[key]["fde"]) - 4}">{ "default" if key == "default" else "constant velocity"}</text>')
    svg.append("</svg>")
    with open(os.path.join(site, "learning-curve.svg"), "w") as f:
        f.write("\n".join(svg) + "\n")


if __name__ == "__main__":
    main()
