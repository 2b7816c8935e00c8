"""A Python grpcio client against a running tpose-server: the way a planner team would call it.

Usage: client_test.py HOST:PORT DATA_FILE. Generates the stubs from proto/ with grpcio-tools,
streams real ETH/UCY tracks (eth-ucy format) frame by frame, checks the predictions, calls
Predict and GetModelInfo, and exits non-zero on any failure.
"""
import math
import os
import subprocess
import sys
import tempfile

import grpc

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def stubs():
    out = tempfile.mkdtemp()
    subprocess.run(
        [sys.executable, "-m", "grpc_tools.protoc", "-I", os.path.join(ROOT, "proto"),
         f"--python_out={out}", f"--grpc_python_out={out}", "tpose/v1/tpose.proto"],
        check=True,
    )
    for d in ("tpose", "tpose/v1"):
        open(os.path.join(out, d, "__init__.py"), "a").close()
    sys.path.insert(0, out)
    from tpose.v1 import tpose_pb2, tpose_pb2_grpc  # noqa: E402
    return tpose_pb2, tpose_pb2_grpc


def tracks(path):
    """Frames of an eth-ucy file: {frame: [(person, x, y)]} at 10 frames = 0.4 s."""
    frames = {}
    with open(path) as f:
        for line in f:
            if line.strip():
                fr, p, x, y = line.split()
                frames.setdefault(int(float(fr)), []).append((p, float(x), float(y)))
    return frames


def main():
    addr, data = sys.argv[1], sys.argv[2]
    pb, rpc = stubs()
    ch = grpc.insecure_channel(addr)
    stub = rpc.PredictorStub(ch)
    info = stub.GetModelInfo(pb.GetModelInfoRequest())
    assert info.default_model == "default", info
    dt = info.models[0].dt
    frames = tracks(data)
    keys = sorted(frames)[:60]

    def requests():
        for i, k in enumerate(keys):
            req = pb.TrackRequest(stamp=k / 25.0, frame_id=str(k))
            if i == 0:
                req.options.horizon_steps = 8
                req.options.samples = 10
                req.options.seed = 3
            for p, x, y in frames[k]:
                req.poses.add(track_id=p, x=x, y=y)
            yield req

    n_pred = 0
    for i, resp in enumerate(stub.Track(requests(), metadata=[("x-session-key", "python-test")])):
        assert resp.frame_id == str(keys[i]), (resp.frame_id, keys[i])
        assert len(resp.results) == len(frames[keys[i]])
        for r in resp.results:
            if r.WhichOneof("result") == "prediction":
                n_pred += 1
                steps = r.prediction.steps
                assert len(steps) == 8
                for k, s in enumerate(steps):
                    assert abs(s.t - (resp.stamp + dt * (k + 1))) < 1e-6
                    assert all(math.isfinite(v) for v in (s.x, s.y, s.yaw, s.cov_xx, s.cov_yy))
                    assert s.cov_xx >= 0 and s.cov_yy >= 0
            else:
                assert r.error.code == pb.Error.CODE_WARMING_UP, r
    assert n_pred > 50, n_pred

    hist = [pb.TimedPose(t=0.4 * i, x=0.5 * i, y=0.0) for i in range(8)]
    pr = stub.Predict(pb.PredictRequest(track_id="walker", history=hist))
    last = pr.prediction.steps[-1]
    assert last.x > 3.5, f"a walker along +x keeps walking: {last.x}"
    try:
        stub.Predict(pb.PredictRequest(track_id="x", history=[]))
        raise AssertionError("empty history accepted")
    except grpc.RpcError as e:
        assert e.code() == grpc.StatusCode.INVALID_ARGUMENT, e
    print(f"python client: {n_pred} predictions, Predict and errors as specified")


if __name__ == "__main__":
    main()
