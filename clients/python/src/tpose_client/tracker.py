"""A robot's Track session that outlives its streams (the Rust client's ``Tracker``). A frame
that finds the stream broken reconnects; the first frame of each new stream carries the
stream's options and re-warms every track from its ring of accepted poses."""
from dataclasses import dataclass, field
from typing import List, Optional, Sequence, Tuple, Union

from ._proto import tpose_pb2 as pb
from .client import Client, TrackStream
from .config import ClientConfig
from .results import Answer
from .rewarm import Rewarm

Pose = Union[Tuple[str, float, float], Tuple[str, float, float, Optional[float]]]


@dataclass
class Frame:
    """One tracker message: its time, each person's ``(track_id, x, y)`` or
    ``(track_id, x, y, yaw)``, and the tracks that ended since the last frame."""

    stamp: float
    poses: Sequence[Pose]
    ended: Sequence[str] = field(default_factory=list)
    frame_id: str = ""

    def request(self) -> pb.TrackRequest:
        req = pb.TrackRequest(stamp=self.stamp, frame_id=self.frame_id,
                              ended_track_ids=list(self.ended))
        for p in self.poses:
            o = req.poses.add(track_id=p[0], x=p[1], y=p[2])
            if len(p) > 3 and p[3] is not None:
                o.yaw = p[3]
        return req


class Tracker:
    """A Track session across reconnects, one frame in flight: :meth:`send` returns its answer.
    When a stream fails, ``send`` raises the error and the next ``send`` opens a new stream
    (the caller chooses how long to wait: :func:`tpose_client.is_retryable`)."""

    def __init__(self, config: ClientConfig, options: Optional[pb.PredictionOptions] = None,
                 ring_len: int = 40):
        self.config = config
        self.options = options if options is not None else pb.PredictionOptions()
        self.rewarm = Rewarm(ring_len)
        self.reconnects = 0
        self._client: Optional[Client] = None
        self._stream: Optional[TrackStream] = None

    def send(self, frame: Union[Frame, pb.TrackRequest]) -> Answer:
        req = frame.request() if isinstance(frame, Frame) else frame
        if req.HasField("options"):
            self.options = pb.PredictionOptions()
            self.options.CopyFrom(req.options)
        if self._stream is None:
            if self._client is None:
                self._client = Client(self.config)
            self._stream = self._client.track()
        new_stream = self._stream.is_new()
        if new_stream and not req.HasField("options"):
            req.options.CopyFrom(self.options)
        counts = self.rewarm.prepare(req, new_stream)
        history = {o.track_id: n for o, n in zip(req.poses, counts)}
        try:
            response = self._stream.call(req)
        except BaseException:
            self.rewarm.unanswered()
            self._stream = None
            self.reconnects += 1
            # A new connection too: the server may be a new one behind the same address.
            if self._client is not None:
                self._client.close()
            self._client = None
            raise
        self.rewarm.answered(response)
        return Answer.of(response, new_stream, history)

    def close(self) -> None:
        if self._stream is not None:
            self._stream.close()
        if self._client is not None:
            self._client.close()
        self._stream = self._client = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def frames_of(people: List[Tuple[float, str, float, float]]) -> List[Frame]:
    """Groups ``(t, track_id, x, y)`` rows into frames by time (a helper for replaying logs)."""
    by = {}
    for t, tid, x, y in people:
        by.setdefault(t, []).append((tid, x, y))
    return [Frame(stamp=t, poses=ps) for t, ps in sorted(by.items())]
