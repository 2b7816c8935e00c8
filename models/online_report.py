"""Writes models/online/results.md from models/online.sh's raw JSON (stdin: none; argv[1]: raw)."""
import json
import os
import sys

raw = sys.argv[1]


def load(name):
    p = os.path.join(raw, name)
    return json.load(open(p)) if os.path.exists(p) else None


ROWS = [
    ("loo-eth-ucy", "ETH/UCY test scenes", "leave-one-out (trained on ATC + L-CAS)"),
    ("loo-atc", "ATC test persons", "leave-one-out (trained on ETH/UCY + L-CAS)"),
    ("loo-lcas", "L-CAS test persons", "leave-one-out (trained on ETH/UCY + ATC)"),
    ("default-atc", "ATC test persons", "default (trained on ATC's training persons too)"),
    ("default-lcas", "L-CAS test persons", "default (trained on L-CAS's training persons too)"),
]

print("# Online correction through the server\n")
print("Made by `models/online.sh`: a real client (`examples/site_replay.rs`) streams each site's")
print("test people at their own stamps (the clock compressed), default options (sampled, K = 20,")
print("12 steps of 0.4 s), to a `tpose-server` serving the model with `online.enabled` on and")
print("off; scored client side over the last 70 % of the predictions (the first 30 % is warm-up).")
print("Targets: 39.3 % inside 1σ, 86.5 % inside 2σ. Areas are the mean 2σ ellipse (m²): as")
print("served, with the fitted radii, and with a per-step oracle scale fitted on the same")
print("outcomes to hold exactly 86.5 %. ADE (m) over all 12 steps: the served mean; the model")
print("alone (the run with the correction off); constant velocity from the same history.\n")
print("| people | model | run | in 1σ % | in 2σ % | at step 3 / 5 / 12 (2σ %) | whole path in 2σ % "
      "| 2σ area served / fitted / oracle | ADE served | ÷ model alone | ÷ cv |")
print("|---|---|---|---|---|---|---|---|---|---|---|")
for key, people, model in ROWS:
    on, off = load(f"{key}-on.json"), load(f"{key}-off.json")
    if not on or not off:
        continue
    for run, r in (("online", on), ("fitted", off)):
        st = {s["step"]: s for s in r["steps"]}
        at = " / ".join(f"{100 * st[k]['inside_2sigma']:.1f}" for k in (3, 5, 12))
        print(f"| {people} | {model} | {run} | {100 * r['inside_1sigma']:.1f} | "
              f"{100 * r['inside_2sigma']:.1f} | {at} | {100 * r['path_inside_2sigma']:.1f} | "
              f"{r['area_2sigma_served']:.2f} / {r['area_2sigma_fitted']:.2f} / "
              f"{r['area_2sigma_oracle']:.2f} | {r['ade_served']:.3f} | "
              f"{r['ade_served'] / off['ade_served']:.3f} | {r['ade_served'] / r['ade_cv']:.3f} |")

print("\nPer step (online runs; 1σ % / 2σ %):\n")
print("| people | model | " + " | ".join(str(k) for k in range(1, 13)) + " |")
print("|---|---|" + "---|" * 12)
for key, people, model in ROWS:
    on = load(f"{key}-on.json")
    if not on:
        continue
    cells = " | ".join(f"{100 * s['inside_1sigma']:.0f} / {100 * s['inside_2sigma']:.0f}"
                       for s in on["steps"])
    print(f"| {people} | {model.split(' ')[0]} | {cells} |")

print("\n## Learning curve (offline replay, the same core code: `tpose-train eval --online`)\n")
print("Share inside 2σ (and 1σ) per stretch of outcomes since cold start, leave-one-out models on")
print("their held-out sites' test parts; the learning curve plot is `learning-curve.svg`.\n")
curves = {}
for key, people, _ in ROWS[:3]:
    r = load(f"offline-{key}.json")
    if not r:
        continue
    curves[people] = r["curve"]
    p = r["pooled"]
    print(f"- {people}: offline after warm-up in 1σ {100 * p['inside_1sigma']:.1f} %, "
          f"in 2σ {100 * p['inside_2sigma']:.1f} %, ADE served {p['ade_served']:.3f} / model "
          f"{p['ade_model']:.3f} / cv {p['ade_cv']:.3f} / gated {p['ade_gated']:.3f}")
    pts = r["curve"]
    sel = [pts[i] for i in sorted({0, 1, 2, 4, 8, 16, 32, len(pts) - 1}) if i < len(pts)]
    print("  " + ", ".join(f"{c['outcomes']}: {100 * c['inside_2sigma']:.0f} % ({100 * c['inside_1sigma']:.0f} %)"
                           for c in sel))

# A small SVG of the curves (no plotting library needed).
W, H, PAD = 640, 320, 40
colors = ["#1f77b4", "#d62728", "#2ca02c"]
svg = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{W}" height="{H}" font-family="sans-serif" font-size="11">',
       f'<rect width="{W}" height="{H}" fill="white"/>']
import math
xmax = max((c[-1]["outcomes"] for c in curves.values() if c), default=1)
def X(n): return PAD + (W - 2 * PAD) * math.log10(max(n, 1)) / math.log10(max(xmax, 10))
def Y(v): return H - PAD - (H - 2 * PAD) * v
for level, label in ((0.865, "86.5 %"), (0.393, "39.3 %")):
    svg.append(f'<line x1="{PAD}" x2="{W - PAD}" y1="{Y(level):.1f}" y2="{Y(level):.1f}" stroke="#999" stroke-dasharray="4"/>')
    svg.append(f'<text x="{W - PAD + 2}" y="{Y(level) + 4:.1f}">{label}</text>')
svg.append(f'<line x1="{PAD}" x2="{PAD}" y1="{PAD}" y2="{H - PAD}" stroke="black"/>')
svg.append(f'<line x1="{PAD}" x2="{W - PAD}" y1="{H - PAD}" y2="{H - PAD}" stroke="black"/>')
svg.append(f'<text x="{W / 2 - 120}" y="{H - 8}">outcomes since cold start (log scale)</text>')
svg.append(f'<text x="4" y="{PAD - 10}">share inside 2σ (solid) and 1σ (dashed)</text>')
for (name, c), col in zip(curves.items(), colors):
    for key, dash in (("inside_2sigma", ""), ("inside_1sigma", ' stroke-dasharray="3"')):
        pts = " ".join(f"{X(p['outcomes']):.1f},{Y(p[key]):.1f}" for p in c)
        svg.append(f'<polyline fill="none" stroke="{col}" points="{pts}"{dash}/>')
    svg.append(f'<text x="{PAD + 10}" y="{PAD + 14 * (1 + list(curves).index(name))}" fill="{col}">{name}</text>')
svg.append("</svg>")
open(os.path.join(os.path.dirname(raw.rstrip('/')), "learning-curve.svg"), "w").write("\n".join(svg))
