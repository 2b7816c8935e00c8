"""A planner's client in Python, to copy: stream frames, read predictions, reconnect with re-warm.

    pip install grpcio grpcio-tools
    python examples/planner_client.py 127.0.0.1:50051

The stubs are generated from the repository's proto/ into a temporary folder at start (in your
own project, generate them once with `python -m grpc_tools.protoc` and import them instead).
"""
import collections
import os
import subprocess
import sys
import tempfile
import time

import grpc


def _stubs():
    """The tpose.v1 message and service modules, generated from proto/ beside this script."""
    proto = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "proto")
    out = tempfile.mkdtemp()
    subprocess.run(
        [sys.executable, "-m", "grpc_tools.protoc", "-I", proto, f"--python_out={out}",
         f"--grpc_python_out={out}", "tpose/v1/tpose.proto"],
        check=True,
    )
    sys.path.insert(0, out)
    from tpose.v1 import tpose_pb2, tpose_pb2_grpc  # noqa: E402
    return tpose_pb2, tpose_pb2_grpc


pb, rpc = _stubs()

HISTORY_S = 16.0  # seconds of history to re-warm a track: the server's ring, 40 steps of 0.4 s


def main(addr):
    recent = collections.defaultdict(collections.deque)
    state = {"t": 0.0}
    while state["t"] < 4.0:
        stub = rpc.PredictorStub(grpc.insecure_channel(addr))

        def frames():
            first = True
            while state["t"] < 4.0:
                state["t"] += 0.1
                t = state["t"]
                req = pb.TrackRequest(stamp=t, frame_id=f"{t:.1f}")
                if first:
                    req.options.horizon_steps = 12
                    req.options.samples = 20
                for pid, x, y in (("alice", 1.2 * t, 0.0), ("bob", 5.0, 0.8 * t)):
                    o = req.poses.add(track_id=pid, x=x, y=y)
                    if first:  # re-warm after a (re)connect
                        o.history.extend(recent[pid])
                    recent[pid].append(pb.TimedPose(t=t, x=x, y=y))
                    while recent[pid][0].t < t - HISTORY_S:
                        recent[pid].popleft()
                first = False
                yield req
                time.sleep(0.1)  # a tracker's 10 Hz

        try:
            for resp in stub.Track(frames(), metadata=[("x-session-key", "robot-7")]):
                for r in resp.results:
                    if r.WhichOneof("result") == "prediction":
                        s = r.prediction.steps[-1]
                        print(f"{r.track_id} t={resp.stamp:.1f}: at ({s.x:.2f}, {s.y:.2f}) in {s.t - resp.stamp:.1f} s")
                    else:
                        print(f"{r.track_id}: {r.error.message}")
        except grpc.RpcError as e:  # INTERNAL via a proxy, UNAVAILABLE at shutdown
            print(f"stream broke ({e.code()}): reconnecting", file=sys.stderr)


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "127.0.0.1:50051")
