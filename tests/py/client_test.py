"""A Python grpcio client against a running tpose-server: the way a planner team would call it.

Usage: client_test.py HOST:PORT DATA_FILE. Uses the stubs of tpose_stubs.py (generated from proto/),
streams real ETH/UCY tracks (eth-ucy format) frame by frame, checks the predictions, calls
Predict and GetModelInfo, and exits non-zero on any failure.
"""
import math
import sys

import grpc

from tpose_stubs import pb, rpc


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
                    # The default model's calibrated regions (sampled mode): 0 < r1 < r2.
                    assert 0 < s.region_radius_1sigma < s.region_radius_2sigma, s
            else:
                # Sent all at once: frames behind newer ones are taken in but not predicted.
                assert r.error.code in (pb.Error.CODE_WARMING_UP, pb.Error.CODE_SKIPPED), r
        if i == len(keys) - 1:
            assert any(r.WhichOneof("result") == "prediction" for r in resp.results), resp
    assert n_pred > 0, n_pred

    hist = [pb.TimedPose(t=0.4 * i, x=0.5 * i, y=0.0) for i in range(8)]
    pr = stub.Predict(pb.PredictRequest(track_id="walker", history=hist))
    last = pr.prediction.steps[-1]
    assert last.x > 3.5, f"a walker along +x keeps walking: {last.x}"
    # A client that compresses its calls gets the same answer.
    zipped = rpc.PredictorStub(grpc.insecure_channel(addr, compression=grpc.Compression.Gzip))
    assert zipped.Predict(pb.PredictRequest(track_id="walker", history=hist)) == pr
    try:
        stub.Predict(pb.PredictRequest(track_id="x", history=[]))
        raise AssertionError("empty history accepted")
    except grpc.RpcError as e:
        assert e.code() == grpc.StatusCode.INVALID_ARGUMENT, e
    print(f"python client: {n_pred} predictions, Predict and errors as specified")


if __name__ == "__main__":
    main()
