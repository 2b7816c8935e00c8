"""The results table of models/site-loop.sh: what `tpose-train adapt` decided on ATC's log, and
the served model before and after on the held-out ATC persons and ETH/UCY's test scenes.

Usage: site_loop_report.py OUT > models/site-loop/results.md
"""
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from cross_site_report import metrics  # noqa: E402


def load(out, name):
    with open(os.path.join(out, name + ".json")) as f:
        return json.load(f)


def main(out):
    v = load(out, "verdict")
    replay = [json.loads(line) for line in open(os.path.join(out, "replay.jsonl"))]
    print("# The site loop's job on ATC: results of `models/site-loop.sh`\n")
    print(f"Replayed through the server on `models/default-eth-ucy.onnx`: {len(replay)} ATC hours "
          f"(held-out persons not replayed). Then `tpose-train adapt --promote` on its log, once: "
          f"{v['log_tracks']} log tracks in its training part, {v['rehearsed_tracks']} tracks of "
          f"the served model's own data rehearsed.\n")
    s, o = v["site"], v["old_sites"]
    print("| gate | data | served ADE | candidate ADE | rule | holds |")
    print("|---|---|---|---|---|---|")
    print(f"| the site | {s['data']}, {s['windows']} windows | {s['current']['ade']:.3f} | "
          f"{s['candidate']['ade']:.3f} | ≥ {100 * s['margin']:.0f} % better, calibration no worse | "
          f"{'yes' if s['replace'] else 'no'} |")
    print(f"| the old sites | {o['data']} | {o['served_ade']:.3f} | {o['candidate_ade']:.3f} | "
          f"≤ {100 * o['forget_margin']:.0f} % worse | {'yes' if o['no_worse'] else 'no'} |")
    print(f"\nPromoted: **{'yes' if v['promoted'] else 'no'}** ({v['served_version']} → "
          f"{v['candidate_version'] if v['promoted'] else v['served_version']}).\n")
    print("| people | predictor | ADE | FDE | ÷ constant velocity | in 1σ % | in 2σ % |")
    print("|---|---|---|---|---|---|---|")
    for name, label in (("atc", "held-out ATC persons"), ("eth", "ETH/UCY test scenes")):
        cv = metrics(load(out, f"{name}-cv"))[1]
        for m, who in (("cv", "constant velocity"), ("before", "served before (default-eth-ucy)"),
                       ("after", "served after the job")):
            _, ade, fde, _, _, c1, c2 = metrics(load(out, f"{name}-{m}"))
            cell = lambda c: "-" if c is None else f"{c:.1f}"
            print(f"| {label} | {who} | {ade:.3f} | {fde:.3f} | {ade / cv:.3f} | {cell(c1)} | {cell(c2)} |")


if __name__ == "__main__":
    main(sys.argv[1])
