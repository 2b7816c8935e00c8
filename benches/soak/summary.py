"""The soak's summary from its raw files (rss.tsv, load.jsonl, kill.jsonl, term.jsonl,
faults.env): failed frames, RSS growth after the warm-up, the gauges after the clients left, the
reconnects and re-warms after a SIGKILL, the exit after a SIGTERM under load. Writes summary.md
beside them.
Usage: summary.py OUT SESSIONS_AFTER TRACKS_AFTER SECONDS
"""
import json
import statistics
import sys

WARM_S, WINDOW_S = 60, 300


def main():
    out, sessions, tracks, secs = sys.argv[1:5]
    faults = dict(l.strip().split("=", 1) for l in open(f"{out}/faults.env") if "=" in l)
    code = int(faults["term_exit_code"])
    exit_s, grace = float(faults["term_exit_s"]), float(faults["grace_s"])
    kill = [json.loads(l) for l in open(f"{out}/kill.jsonl") if l.strip()][0]
    streams = int(kill["streams"])
    rows = [l.split("\t") for l in open(f"{out}/rss.tsv").read().split("\n")[1:] if l.strip()]
    rss = [(int(r[0]), int(r[1])) for r in rows if len(r) > 1 and r[1]]
    warm = [(t, k) for t, k in rss if t >= WARM_S] or rss
    t_end = warm[-1][0]
    first = [k for t, k in warm if t < WARM_S + WINDOW_S]
    last = [k for t, k in warm if t > t_end - WINDOW_S]
    # Growth: the median of the last five minutes against the first five after the warm-up (a
    # single sample swings by 10-20 % with the allocator's segments, a median does not).
    growth = 100.0 * (statistics.median(last) - statistics.median(first)) / statistics.median(first)
    swing = 100.0 * (max(k for _, k in warm) - min(k for _, k in warm)) / min(k for _, k in warm)
    load = [json.loads(l) for l in open(f"{out}/load.jsonl") if l.strip()]
    failed = sum(int(r.get("stream_errors", 0)) + int(r.get("track_errors", 0)) for r in load)
    checks = [
        ("failed frames (stream and track errors)", str(failed), "0", failed == 0),
        ("RSS median, first 5 min after 60 s, last 5 min (KiB)",
         f"{statistics.median(first):.0f}, {statistics.median(last):.0f}", "", True),
        ("RSS growth after warm-up (medians)", f"{growth:.1f} %", "< 5 %", growth < 5),
        ("RSS swing after warm-up (min to max sample)", f"{swing:.1f} %", "", True),
        ("active sessions, tracks after the clients left", f"{sessions}, {tracks}", "0, 0",
         sessions == "0" and tracks == "0"),
        ("SIGKILL mid-load, restart: server up again after (s)", f"{float(faults['restart_s']):.1f}",
         "", True),
        ("… streams that reconnected, of those open", f"{kill['reconnects']} of {streams}",
         f"{streams} of {streams}", int(kill["reconnects"]) >= streams),
        ("… streams that failed for good", str(kill["stream_errors"]), "0",
         int(kill["stream_errors"]) == 0),
        ("… tracks that re-warmed but answered WARMING_UP", str(kill["tracks_lost"]), "0",
         int(kill["tracks_lost"]) == 0),
        ("SIGTERM mid-load: exit code", str(code), "0", code == 0),
        ("… seconds to exit, against shutdown_grace_s", f"{exit_s:.2f} of {grace:.0f}",
         f"< {grace + 1:.0f}", exit_s < grace + 1),
    ]
    ok = all(c[3] for c in checks)
    with open(f"{out}/summary.md", "w") as f:
        f.write(f"# Soak and faults: {secs} s (`benches/soak/run.sh {secs}`)\n\n")
        f.write("| measure | value | bound | holds |\n|---|---|---|---|\n")
        for name, value, bound, held in checks:
            f.write(f"| {name} | {value} | {bound} | {'yes' if held else '**no**'} |\n")
        for r in load:
            f.write(f"\nload: `{json.dumps(r)}`\n")
        f.write(f"\nSIGKILL phase load: `{json.dumps(kill)}`\n")
        f.write(f"\n{'PASS' if ok else 'FAIL'}\n")
    print(open(f"{out}/summary.md").read())
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
