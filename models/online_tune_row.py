"""One row of models/online/tuning.md from `tpose-train eval --online --json` (stdin)."""
import json
import sys

d = json.load(sys.stdin)
p = d["pooled"]
st = {s["step"]: s for s in d["steps"]}


def at(key):
    return " / ".join(f"{100 * st[i][key]:.1f}" for i in (3, 5, 12))


print(f"| {sys.argv[1]} | {sys.argv[2]} | {100 * p['inside_1sigma']:.1f} | {at('inside_1sigma')} | "
      f"{100 * p['inside_2sigma']:.1f} | {at('inside_2sigma')} | "
      f"{p['area_2sigma_served']:.2f} / {p['area_2sigma_oracle']:.2f} | "
      f"{p['ade_served'] / p['ade_cv']:.3f} |")
