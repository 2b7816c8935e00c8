"""Writes the markdown results table of benches/run.sh from its raw JSON lines.

Usage: report.py RAW_DIR > benches/results/README.md
"""
import json
import os
import statistics
import sys


def lines(raw, name):
    path = os.path.join(raw, name)
    if not os.path.exists(path):
        return []
    return [json.loads(x) for x in open(path) if x.strip().startswith("{")]


def fastest(rows):
    """Per (model, batch), the round with the lowest median, in first-seen order."""
    out = {}
    for r in rows:
        k = (r["model"], r["batch"])
        if k not in out or r["median_us"] < out[k]["median_us"]:
            out[k] = r
    return list(out.values())


def by_round(rows):
    """Per (model, batch), the medians of every round in the order they ran."""
    out = {}
    for r in rows:
        out.setdefault((r["model"], r["batch"]), []).append(r["median_us"])
    return out


def gflops(row, us):
    """GFLOP/s of one step of `row`'s model and batch taking `us` µs (2 FLOP per MAC)."""
    return 2 * row["macs_per_row"] * row["batch"] / us / 1e3


def paired_table(p, rows, peak):
    """The paired step rounds (benches/step/main.rs, TPOSE_STEP_PAIRED): per model and batch, each
    engine's median over its blocks and the ratio within each pair, its median and quartiles."""
    groups = {}
    for r in rows:
        groups.setdefault((r["model"], r["batch"]), []).append(r)
    p("| model | batch | pairs | tract (µs) | onnxruntime (µs) | tract / onnxruntime: median of the pairs | quartiles | pairs tract faster | tract GFLOP/s | of peak | fastest blocks: tract; onnxruntime (µs) | tract's fastest, of peak |")
    p("|---|---|---|---|---|---|---|---|---|---|---|---|")
    full = peak["gflops_per_core"] if peak and peak["gflops_per_core"] else float("nan")
    for (model, batch), g in groups.items():
        t = statistics.median(r["tract_us"] for r in g)
        o = statistics.median(r["ort_us"] for r in g)
        ratios = [r["tract_us"] / r["ort_us"] for r in g]
        # Linear interpolation between order statistics, as numpy's default.
        q1, med, q3 = statistics.quantiles(ratios, n=4, method="inclusive")
        faster = sum(x < 1 for x in ratios)
        # The peak is the core at full speed: the fastest block is the fairer measure against it.
        tmin = min(r["tract_us"] for r in g)
        omin = min(r["ort_us"] for r in g)
        size = f"{g[0]['layers']} layer{'s' if g[0]['layers'] > 1 else ''} × {g[0]['hidden']}"
        p(f"| {model} ({size}) | {batch} | {len(g)} | {t:.0f} | {o:.0f} | **{med:.2f}×** | "
          f"{q1:.2f}-{q3:.2f}× | {faster} of {len(g)} | {gflops(g[0], t):.1f} | "
          f"{100 * gflops(g[0], t) / full:.0f} % | {tmin:.0f}; {omin:.0f} | "
          f"{100 * gflops(g[0], tmin) / full:.0f} % |")


def sustained(rows, max_p99=100.0):
    """Largest level with p99 < max_p99, no errors and every offered frame sent."""
    best = None
    for r in rows:
        ok = (r["p99_ms"] < max_p99 and r["stream_errors"] + r["track_errors"] == 0
              and r["frames_per_s"] >= 0.95 * r["offered_frames_per_s"])
        if not ok:
            break
        best = r
    return best


def main():
    raw = sys.argv[1]
    out = []
    p = out.append
    p("# Benchmarks (`benches/run.sh`)\n")
    p(open(os.path.join(raw, "machine.txt")).read().strip().replace("\n", "; ") + "\n")
    peaks = [r for r in lines(raw, "step-tract.jsonl") if r.get("peak")]
    peak = max(peaks, key=lambda r: r["gflops_per_core"]) if peaks else None
    tract = fastest(r for r in lines(raw, "step-tract.jsonl") if not r.get("peak"))
    ort = fastest(lines(raw, "step-ort.jsonl"))
    # The rounds alternate, so round i of tract and round i of onnxruntime ran minutes apart at
    # most: their ratio is less exposed to this machine's drifts than the ratio of the bests.
    tract_rounds = by_round(r for r in lines(raw, "step-tract.jsonl") if not r.get("peak"))
    ort_rounds = by_round(lines(raw, "step-ort.jsonl"))
    rounds = max(1, len(peaks))
    p("## Model step, one thread (median per call)\n")
    if peak:
        p(f"fp32 peak of one core: {peak['fma_pipes']} FMA pipes × {peak['lanes']} lanes × 2 FLOP × "
          f"{peak['mhz']:.0f} MHz = **{peak['gflops_per_core']:.1f} GFLOP/s** ({peak['cpu']}, "
          f"family {peak['family']} model {peak['model']}; the derivation is in `benches/step/main.rs`).\n")
        gemm = lines(raw, "gemm.jsonl")
        if gemm:
            g = max(gemm, key=lambda r: r["gflops"])
            p(f"A check of that peak: the best one-thread SGEMM here (the best of {len(gemm)} rounds, {g['blas']}, "
              f"{g['n']}³) runs {g['gflops']:.1f} GFLOP/s, "
              f"{100 * g['gflops'] / peak['gflops_per_core']:.0f} % of it "
              f"(`benches/peer/gemm_check.py`).\n")
        p(f"tract kernels: `kernels = auto` → TRACT_CPU_ISA `{peak.get('tract_cpu_isa') or '(native)'}` "
          "(`core/src/model/kernels.rs`).\n")
    paired = [r for r in lines(raw, "step-paired.jsonl") if r.get("paired")]
    if paired:
        blocks = paired[0].get("block_seconds", 0.05)
        p("### Paired blocks: the ratio within each pair (the target's measure)\n")
        p(f"tract and onnxruntime take turns on one core (`taskset`), in blocks of {1e3 * blocks:.0f} ms "
          "(at least 20 calls, the median of each block), tract first in every other pair: the two blocks "
          "of a pair see the same mood of this machine, whose speed swings by up to 1.5× within "
          "seconds. `TPOSE_STEP_PAIRED=\"python benches/peer/ort_bench.py --serve\" taskset -c 1 "
          "cargo bench --bench step -- MODELS`.\n")
        paired_table(p, paired, peak)
        p(f"\n### Each engine alone, the best of {rounds} alternating rounds\n")
    p("| model | batch | tract (µs) | onnxruntime (µs) | tract / onnxruntime | round by round | tract GFLOP/s | of peak |")
    p("|---|---|---|---|---|---|---|---|")
    for t in tract:
        o = next((r for r in ort if r["model"] == t["model"] and r["batch"] == t["batch"]), None)
        gf = gflops(t, t["median_us"])
        frac = gf / peak["gflops_per_core"] if peak and peak["gflops_per_core"] else float("nan")
        ratio = t["median_us"] / o["median_us"] if o else float("nan")
        k = (t["model"], t["batch"])
        pairs = zip(tract_rounds.get(k, []), ort_rounds.get(k, []))
        each = ", ".join(f"{a / b:.2f}" for a, b in pairs)
        size = f"{t['layers']} layer{'s' if t['layers'] > 1 else ''}" + (f" × {t['hidden']}" if "hidden" in t else "")
        p(f"| {t['model']} ({size}) | {t['batch']} | "
          f"{t['median_us']:.0f} | {o['median_us'] if o else float('nan'):.0f} | {ratio:.2f}× | {each} | "
          f"{gf:.1f} | {100 * frac:.0f} % |")
    if ort:
        p(f"\nonnxruntime: `{ort[0]['engine']}`, CPU provider, intra- and inter-op threads 1.\n")
    p("## End to end: tpose-server against the Python peer (default model, 20 samples × 12 steps)\n")
    parity = os.path.join(raw, "parity.txt")
    if os.path.exists(parity):
        p(f"Same predictions: {open(parity).read().strip()}.\n")
    p("| server | one track p50 (ms) | one track p99 (ms) |")
    p("|---|---|---|")
    for name in ("tpose", "peer"):
        for r in lines(raw, f"one-{name}.jsonl"):
            p(f"| {name} | {r['p50_ms']:.2f} | {r['p99_ms']:.2f} |")
    p("")
    p("Tracks at 2.5 Hz, 10 per stream, 10 s per level; the two servers take turns at each level "
      "(the same moods of the machine for both), and a level that misses is tried once more "
      "(the row shows the last try).\n")
    p("| server | tracks | streams | frames/s (offered) | predictions/s | p50 (ms) | p95 (ms) | p99 (ms) | errors |")
    p("|---|---|---|---|---|---|---|---|---|")
    best = {}
    for name in ("tpose", "peer"):
        rows = lines(raw, f"load-{name}.jsonl")
        best[name] = sustained(rows)
        for r in rows:
            p(f"| {name} | {r['tracks']} | {r['streams']} | {r['frames_per_s']:.1f} "
              f"({r['offered_frames_per_s']:.1f}) | {r['predictions_per_s']:.0f} | {r['p50_ms']:.1f} | "
              f"{r['p95_ms']:.1f} | {r['p99_ms']:.1f} | {r['stream_errors'] + r['track_errors']} |")
    p("")
    bt, bp = best.get("tpose"), best.get("peer")
    nt, npeer = (bt or {}).get("tracks", 0), (bp or {}).get("tracks", 0)
    p(f"Sustained at 2.5 Hz with p99 < 100 ms, no errors, every offered frame sent: "
      f"**tpose-server {nt} tracks**, Python peer {npeer} tracks"
      + (f": **{nt / npeer:.1f}×**." if npeer else ".") + "\n")
    mem = lines(raw, "mem.jsonl")
    if mem:
        p("## Memory per active track\n")
        p("RSS of the server process while streams of 1000 tracks each stay open and idle. Literal: "
          "(RSS with 10 000 tracks − RSS with none) / 10 000, which also counts what the first "
          "frames allocated once; marginal: (10 000 − 2 000 tracks, same frame size) / 8 000.\n")
        p("| server | RSS empty (MiB) | 2 000 tracks (MiB) | 10 000 tracks (MiB) | per track, literal | per track, marginal | active-tracks gauge |")
        p("|---|---|---|---|---|---|---|")
        for m in mem:
            lit = (m["rss_10000_kb"] - m["rss_empty_kb"]) / 10000
            marg = (m["rss_10000_kb"] - m["rss_2000_kb"]) / 8000
            p(f"| {m['server']} | {m['rss_empty_kb'] / 1024:.1f} | {m['rss_2000_kb'] / 1024:.1f} | "
              f"{m['rss_10000_kb'] / 1024:.1f} | {lit:.2f} KiB | {marg:.2f} KiB | {m['gauge'] or '–'} |")
        p("")
    print("\n".join(out))


if __name__ == "__main__":
    main()
