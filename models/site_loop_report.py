"""The results of models/site-loop.sh: per replayed hour, the served model's live error against
constant velocity's (the server's own metrics and the replaying client's independent scoring),
the shadow's scores and the server's decisions, the job's verdicts; at the end the served model
against the starting one on the held-out ATC persons and ETH/UCY's test scenes; and a figure.

Usage: site_loop_report.py OUT RESULTS_DIR [switch] > RESULTS_DIR/results.md  (writes
live-error.svg; with `switch`, the run where the site changes: switch.svg, no held-out scores)
"""
import json
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from cross_site_report import metrics  # noqa: E402

LINE = re.compile(r'^(\w+)\{([^}]*)\} (\S+)$')


def series(path):
    """Prometheus text → [(name, labels, value)]."""
    out = []
    for line in open(path):
        m = LINE.match(line.strip())
        if m:
            labels = dict(kv.split("=", 1) for kv in re.findall(r'\w+="[^"]*"', m.group(2)))
            out.append((m.group(1), {k: v.strip('"') for k, v in labels.items()}, float(m.group(3))))
    return out


def totals(path):
    """Cumulative sums: served / cv live error and outcomes; shadow pairs and errors; decisions."""
    t = {"served": 0.0, "cv": 0.0, "n": 0.0, "sh_n": 0.0, "sh_served": 0.0, "sh_shadow": 0.0}
    decisions = {}
    for name, lab, v in series(path):
        if name == "tpose_online_error_sum_m" and lab.get("predictor") in ("served", "cv"):
            t[lab["predictor"]] += v
        elif name == "tpose_online_outcomes_total":
            t["n"] += v
        elif name == "tpose_shadow_outcomes_total":
            t["sh_n"] += v
        elif name == "tpose_shadow_error_sum_m":
            t["sh_" + lab["who"]] += v
        elif name == "tpose_shadow_decisions_total":
            decisions[lab["decision"]] = decisions.get(lab["decision"], 0) + v
    return t, decisions


def load(out, name):
    with open(os.path.join(out, name + ".json")) as f:
        return json.load(f)


def svg(points, marks, path):
    """Live error per hour, served (solid) and constant velocity (dashed), promotions marked."""
    w, h, pad = 640, 320, 50
    hours = [p[0] for p in points]
    ys = [v for p in points for v in p[1:] if v is not None]
    lo, hi = min(ys) * 0.9, max(ys) * 1.05
    x = lambda hr: pad + (hr - min(hours)) / max(1, max(hours) - min(hours)) * (w - 2 * pad)
    y = lambda v: h - pad - (v - lo) / (hi - lo) * (h - 2 * pad)
    def line(k, dash):
        pts = " ".join(f"{x(p[0]):.1f},{y(p[k]):.1f}" for p in points if p[k] is not None)
        return f'<polyline fill="none" stroke="black" stroke-width="2" {dash} points="{pts}"/>'
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">',
             f'<rect width="{w}" height="{h}" fill="white"/>',
             line(1, ""), line(2, 'stroke-dasharray="6,4"')]
    for hr, label in marks:
        parts.append(f'<line x1="{x(hr):.1f}" y1="{pad}" x2="{x(hr):.1f}" y2="{h - pad}" stroke="grey" stroke-dasharray="2,3"/>')
        parts.append(f'<text x="{x(hr) + 3:.1f}" y="{pad + 12}">{label}</text>')
    for hr in hours:
        parts.append(f'<text x="{x(hr) - 4:.1f}" y="{h - pad + 16}">{hr}</text>')
    for k in range(5):
        v = lo + (hi - lo) * k / 4
        parts.append(f'<text x="4" y="{y(v) + 4:.1f}">{v:.2f}</text>')
    parts.append(f'<text x="{w / 2 - 90}" y="{h - 8}">replayed hour (served: solid, cv: dashed)</text>')
    parts.append(f'<text x="{pad}" y="20">live mean error (m), the server\'s metrics</text></svg>')
    open(path, "w").write("\n".join(parts))


def main(out, res, switch=False):
    replay = [json.loads(line) for line in open(os.path.join(out, "replay.jsonl"))]
    verdicts = []
    vpath = os.path.join(out, "adapt", "verdicts.jsonl")
    if os.path.exists(vpath):
        verdicts = [json.loads(line) for line in open(vpath)]
    jobs = [json.loads(line) for line in open(os.path.join(out, "jobs.jsonl"))] if os.path.exists(os.path.join(out, "jobs.jsonl")) else []
    if switch:
        print("# The site loop when the site changes: results of `models/site-loop.sh` with SWITCH\n")
    else:
        print("# The site loop on ATC, end to end: results of `models/site-loop.sh`\n")
    settings = os.path.join(out, "settings.txt")
    if os.path.exists(settings):
        print(f"Run as `{open(settings).read().strip()}`.\n")
    people = ("ATC's training hours in time order, then ETH/UCY's test scenes (each a stream, its clock "
              "going on from ATC's)" if switch else "ATC's training hours in time order")
    print(f"A server on `models/default-eth-ucy.onnx` (log, online correction and shadow on); "
          f"{len(replay)} streams of people replayed by a real client (mean mode, 12 steps): {people}; "
          f"the job (`tpose-train adapt`, no `--promote`) after each hour it was scheduled; the shadow "
          f"promotes. Live errors are means over every scored step of the hour: the server's own "
          f"metrics (served mean, after the online correction; constant velocity from the grid poses) "
          f"and the client's scoring of the answers against the people's own rows (constant velocity "
          f"from their last two rows).\n")
    print("| hour | people | predictions | versions answering | live error served / cv (server) | ÷ cv | client: served / cv | shadow pairs: served / shadow | decisions | job after the hour |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    prev, prev_dec = {k: 0.0 for k in ("served", "cv", "n", "sh_n", "sh_served", "sh_shadow")}, {}
    points, marks = [], []
    vi = 0
    for i, r in enumerate(replay, 1):
        t, dec = totals(os.path.join(out, "metrics", f"after-{i}.txt"))
        d = {k: t[k] - prev[k] for k in t}
        served = d["served"] / d["n"] if d["n"] else None
        cv = d["cv"] / d["n"] if d["n"] else None
        sh = f"{d['sh_served'] / d['sh_n']:.3f} / {d['sh_shadow'] / d['sh_n']:.3f} ({d['sh_n']:.0f})" if d["sh_n"] else "-"
        new = {k: v - prev_dec.get(k, 0) for k, v in dec.items() if v - prev_dec.get(k, 0) > 0}
        for k in new:
            marks.append((i, k))
        job = "-"
        n_verdicts = next((j["verdicts"] for j in jobs if j["hour"] == i), None)
        if n_verdicts is not None:
            if n_verdicts > vi:
                v = verdicts[n_verdicts - 1]
                job = (f"candidate {v['candidate_version']}: site {v['site']['candidate']['ade']:.3f} vs "
                       f"{v['site']['current']['ade']:.3f}, old sites {v['old_sites']['candidate_ade']:.3f} vs "
                       f"{v['old_sites']['served_ade']:.3f}: {'passed' if v['passed'] else 'rejected'}")
                vi = n_verdicts
            else:
                job = "nothing new to learn"
        c = (f"{r['client_error_m']:.3f} / {r['client_cv_error_m']:.3f}" if r.get("client_scored") else "-")
        ratio = f"{served / cv:.3f}" if served and cv else "-"
        sv = f"{served:.3f} / {cv:.3f}" if served is not None else "-"
        print(f"| {i} | {r['file']} | {r['predicted']} | {', '.join(r['versions'])} | {sv} | {ratio} | {c} | {sh} | "
              f"{', '.join(f'{k} {v:.0f}' for k, v in new.items()) or '-'} | {job} |")
        points.append((i, served, cv))
        prev, prev_dec = t, dec
    figure = "switch.svg" if switch else "live-error.svg"
    svg(points, marks, os.path.join(res, figure))
    print(f"\n![live error per hour, served against constant velocity, decisions marked]({figure})\n")
    if switch:
        return
    print("At the end, the model served against the one the server started on:\n")
    print("| people | predictor | ADE | FDE | ÷ constant velocity | in 1σ % | in 2σ % |")
    print("|---|---|---|---|---|---|---|")
    for name, label in (("atc", "held-out ATC persons"), ("eth", "ETH/UCY test scenes")):
        cv = metrics(load(out, f"{name}-cv"))[1]
        for m, who in (("cv", "constant velocity"), ("before", "at the start (default-eth-ucy)"),
                       ("after", "served at the end")):
            _, ade, fde, _, _, c1, c2 = metrics(load(out, f"{name}-{m}"))
            cell = lambda c: "-" if c is None else f"{c:.1f}"
            print(f"| {label} | {who} | {ade:.3f} | {fde:.3f} | {ade / cv:.3f} | {cell(c1)} | {cell(c2)} |")


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], len(sys.argv) > 3 and sys.argv[3] == "switch")
