"""The re-warm rule, as the Rust client's rewarm.rs tests it: only poses the server took in
join a ring, a frame refused whole adds none, an unanswered frame adds none, ended and long
unseen tracks are forgotten, and a new stream carries the rings as histories.

    python clients/python/tests/test_rewarm.py      (with tpose_client installed)
"""
from tpose_client import FORGET_AFTER_S, Rewarm, pb


def frame(t, ids, ended=()):
    r = pb.TrackRequest(stamp=t, ended_track_ids=list(ended))
    for i in ids:
        r.poses.add(track_id=i, x=t, y=0.0)
    return r


def answer(codes):
    """codes: {track: None (a prediction) or an Error code}."""
    r = pb.TrackResponse()
    for tid, code in codes.items():
        res = r.results.add(track_id=tid)
        if code is None:
            res.prediction.SetInParent()
        else:
            res.error.code = code
    return r


def test_only_poses_taken_in_join_the_rings():
    w = Rewarm(3)
    for t in (1.0, 2.0):
        w.prepare(frame(t, ["a", "b", "c"]), new_stream=t == 1.0)
        w.answered(answer({"a": None, "b": pb.Error.CODE_WARMING_UP, "c": pb.Error.CODE_INVALID_POSE}))
    assert [p.t for p in w.ring("a")] == [1.0, 2.0]
    assert [p.t for p in w.ring("b")] == [1.0, 2.0]
    assert w.ring("c") == []
    for t in (3.0, 4.0):
        w.prepare(frame(t, ["a"]), new_stream=False)
        w.answered(answer({"a": pb.Error.CODE_SKIPPED}))
    assert [p.t for p in w.ring("a")] == [2.0, 3.0, 4.0], "a ring keeps its last ring_len poses"


def test_a_refused_or_unanswered_frame_adds_nothing():
    w = Rewarm(10)
    w.prepare(frame(1.0, ["a"]), new_stream=True)
    refused = answer({"a": None})
    refused.frame_error.code = pb.Error.CODE_LIMIT_EXCEEDED
    w.answered(refused)
    w.prepare(frame(2.0, ["a"]), new_stream=False)
    w.unanswered()
    w.answered(answer({"a": None}))  # a late answer to nothing prepared
    assert w.ring("a") == []


def test_a_new_stream_carries_the_rings_and_ends_nothing():
    w = Rewarm(10)
    for t in (1.0, 2.0):
        w.prepare(frame(t, ["a", "b"]), new_stream=t == 1.0)
        w.answered(answer({"a": None, "b": None}))
    f = frame(3.0, ["a", "b"], ended=["gone"])
    f.poses[1].history.add(t=2.5, x=1.0, y=1.0)  # a history of its own is kept
    counts = w.prepare(f, new_stream=True)
    assert counts == [2, 1] and [p.t for p in f.poses[0].history] == [1.0, 2.0]
    assert list(f.ended_track_ids) == []


def test_ended_and_long_unseen_tracks_are_forgotten():
    w = Rewarm(10)
    w.prepare(frame(1.0, ["a", "b"]), new_stream=True)
    w.answered(answer({"a": None, "b": None}))
    w.prepare(frame(2.0, ["b"], ended=["a"]), new_stream=False)
    w.answered(answer({"b": None}))
    assert w.tracks() == 1
    w.prepare(frame(2.0 + FORGET_AFTER_S + 1.0, ["c"]), new_stream=False)
    assert w.ring("b") == [] and w.tracks() == 1


if __name__ == "__main__":
    for name, fn in sorted(globals().items()):
        if name.startswith("test_"):
            fn()
            print(f"ok {name}")
