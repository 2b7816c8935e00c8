"""The burst that used to end every stream of a connection (h2's GOAWAY too_many_data_frames):
50 grpcio streams on one channel, each sending 500 one-person frames at once. Every stream must
go on to its last answer. Usage: burst_test.py HOST:PORT
"""
import sys
import threading

import grpc

sys.path.insert(0, __import__("os").path.dirname(__file__))
from tpose_stubs import pb, rpc  # noqa: E402

STREAMS, FRAMES = 50, 500


def main():
    addr = sys.argv[1]
    channel = grpc.insecure_channel(addr)
    stub = rpc.PredictorStub(channel)
    results = [None] * STREAMS

    def run(s):
        def frames():
            for k in range(FRAMES):
                t = 0.1 * k
                req = pb.TrackRequest(stamp=t, frame_id=str(k))
                req.poses.add(track_id="a", x=0.3 * t, y=float(s))
                yield req
        try:
            answers = list(stub.Track(frames(), metadata=[("x-session-key", f"burst-{s}")]))
            # Frames past the client's frames_per_s quota are refused in-band, naming it.
            for a in answers:
                if a.HasField("frame_error"):
                    assert "quota" in a.frame_error.message, a.frame_error
            predicted = sum(r.WhichOneof("result") == "prediction" for a in answers for r in a.results)
            results[s] = (len(answers), predicted > 0)
        except grpc.RpcError as e:
            results[s] = (e.code(), e.details())

    threads = [threading.Thread(target=run, args=(s,)) for s in range(STREAMS)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    bad = [(s, r) for s, r in enumerate(results) if r is None or r[0] != FRAMES]
    assert any(r[1] for r in results), "no stream got a prediction"
    assert not bad, f"{len(bad)} of {STREAMS} streams failed, e.g. {bad[:3]}"
    print(f"burst: {STREAMS} streams x {FRAMES} frames on one channel, all answered")


if __name__ == "__main__":
    main()
