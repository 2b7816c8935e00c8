"""A planner's loop with tpose_client: stream a tracker's people, read each one's predicted
path and 2σ region, and keep going through a server restart (the next frame reconnects and
re-warms every person, so predictions continue at once).

    pip install clients/python          # or the wheel: pip install tpose_client-*.whl
    python clients/python/examples/planner.py [SERVER] [SECONDS]

SERVER defaults to http://127.0.0.1:50051. Prints one JSON line per person and frame.
"""
import json
import sys
import time

from tpose_client import ClientConfig, Frame, Tracker, is_retryable, pb


def people(t):
    """Two people walking at a tracker's 10 Hz: alice along x, bob along y."""
    return [("alice", 1.2 * t, 0.0), ("bob", 5.0, 0.8 * t)]


def main(server="http://127.0.0.1:50051", seconds=6.0):
    options = pb.PredictionOptions(horizon_steps=12, samples=20)
    with Tracker(ClientConfig(server=server), options) as tracker:
        t = 0.0
        while t < seconds:
            t = round(t + 0.1, 1)
            try:
                answer = tracker.send(Frame(stamp=t, poses=people(t)))
            except Exception as e:  # noqa: BLE001 (a planner keeps going on what can be retried)
                if not is_retryable(e):
                    raise
                print(json.dumps({"t": t, "reconnecting": type(e).__name__}), flush=True)
                time.sleep(0.2)
                continue
            for track, p in answer.predictions.items():
                print(json.dumps({
                    "t": t, "track": track, "new_stream": answer.new_stream,
                    "history": answer.history.get(track, 0),
                    "at_4_8_s": [round(v, 3) for v in p.mean[-1].tolist()],
                    "radius_2sigma": round(float(p.radius_2sigma[-1]), 3),
                    "model_version": p.model_version,
                }), flush=True)
            for track, e in answer.errors.items():
                print(json.dumps({"t": t, "track": track, "error": e.name}), flush=True)
            time.sleep(0.1)


if __name__ == "__main__":
    main(*(sys.argv[1:2] or []), *([float(sys.argv[2])] if len(sys.argv) > 2 else []))
