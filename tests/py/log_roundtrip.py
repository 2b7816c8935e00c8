"""The deployment log read back by an independent reader: PyPI `mcap` with `mcap-protobuf-support`.

Usage:
  log_roundtrip.py send HOST:PORT DATA_FILE SENT_FILE   stream real ETH/UCY frames to a server whose
      log is on; write every TrackRequest sent (length-prefixed) and the answering model version.
  log_roundtrip.py check LOG_DIR SENT_FILE [killed]      read every .mcap file of LOG_DIR with the
      protobuf decoder of its own schema and check that each frame sent is there, equal, in order,
      in one session, with the version that answered. `killed`: the server was SIGKILLed, so the
      files have no summary; they are read as a stream up to their last complete record.
Exits non-zero on any failure.
"""
import glob
import os
import struct
import sys

from mcap.exceptions import McapError
from mcap.reader import NonSeekingReader, make_reader
from mcap_protobuf.decoder import DecoderFactory


def frames(path):
    out = {}
    with open(path) as f:
        for line in f:
            if line.strip():
                fr, p, x, y = line.split()
                out.setdefault(int(float(fr)), []).append((p, float(x), float(y)))
    return out


def send(addr, data, sent_path):
    import grpc
    from tpose_stubs import pb, rpc

    stub = rpc.PredictorStub(grpc.insecure_channel(addr))
    fr = frames(data)
    keys = sorted(fr)[:40]
    reqs = []
    for i, k in enumerate(keys):
        req = pb.TrackRequest(stamp=k / 25.0, frame_id=f"f{k}")
        if i == 0:
            req.options.horizon_steps = 8
            req.options.samples = 5
            req.options.seed = 11
        for p, x, y in fr[k]:
            o = req.poses.add(track_id=p, x=x, y=y)
            if i == 5:
                o.yaw = 0.25  # a pose with its own yaw
        if i == 10:
            req.ended_track_ids.append(fr[keys[0]][0][0])
        reqs.append(req)
    versions = set()

    def paced():
        # One frame after another's answer: every frame is predicted, none skipped.
        for r in reqs:
            yield r
            got.wait()
            got.clear()

    import threading
    got = threading.Event()
    n = 0
    for resp in stub.Track(paced()):
        n += 1
        for r in resp.results:
            if r.WhichOneof("result") == "prediction":
                versions.add(r.prediction.model_version)
        got.set()
    assert n == len(reqs), (n, len(reqs))
    assert len(versions) == 1, versions
    with open(sent_path, "wb") as f:
        v = versions.pop().encode()
        f.write(struct.pack("<I", len(v)) + v)
        for r in reqs:
            b = r.SerializeToString()
            f.write(struct.pack("<I", len(b)) + b)
    print(f"sent {len(reqs)} frames")


def check(log_dir, sent_path, killed):
    with open(sent_path, "rb") as f:
        raw = f.read()
    items, i = [], 0
    while i < len(raw):
        (n,) = struct.unpack_from("<I", raw, i)
        items.append(raw[i + 4:i + 4 + n])
        i += 4 + n
    version, sent = items[0].decode(), items[1:]
    files = sorted(glob.glob(os.path.join(log_dir, "*.mcap")))
    assert files, f"no .mcap files in {log_dir}"
    got = []
    for path in files:
        with open(path, "rb") as f:
            if killed:
                reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
            else:
                reader = make_reader(f, decoder_factories=[DecoderFactory()])
                summary = reader.get_summary()
                assert summary is not None and summary.statistics is not None, path
            try:
                # In file order: ordering by log time would read the whole file before the
                # first message, and a killed file's end would lose them all.
                for schema, channel, message, decoded in reader.iter_decoded_messages(
                        log_time_order=False):
                    assert schema.name == "tpose.v1.LoggedFrame", schema.name
                    assert schema.encoding == "protobuf" and channel.topic == "/tpose/frames"
                    got.append((message, decoded))
            except (McapError, EOFError) as e:
                # A killed writer's file ends mid-record: what came before stands.
                assert killed, f"{path}: {e!r}"
    assert len(got) == len(sent), f"{len(got)} frames logged, {len(sent)} sent"
    sessions = {d.session for _, d in got}
    assert len(sessions) == 1 and len(sessions.pop()) == 32, sessions
    last = 0
    for (message, d), s in zip(got, sent):
        assert d.frame.SerializeToString() == s, (d.frame, s)
        assert d.client == "anonymous", d.client
        assert d.model == "default" and d.model_version == version, (d.model, d.model_version)
        assert message.log_time == int(d.received_unix_s * 1e9) or abs(
            message.log_time - d.received_unix_s * 1e9) < 1e3
        assert message.log_time >= last, "in time order"
        last = message.log_time
    print(f"{len(got)} frames read back equal from {len(files)} files")


if __name__ == "__main__":
    if sys.argv[1] == "send":
        sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
        send(sys.argv[2], sys.argv[3], sys.argv[4])
    else:
        check(sys.argv[2], sys.argv[3], len(sys.argv) > 4 and sys.argv[4] == "killed")
