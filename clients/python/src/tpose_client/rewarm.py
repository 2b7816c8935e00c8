"""The re-warm ring: each track's recent poses that the server took in, sent as the track's
history on the first frame of a new stream, so that a reconnect continues every track's
predictions at once instead of warming it up again (the Rust client's ``Rewarm``)."""
import collections
import math
from typing import Dict, List

from ._proto import tpose_pb2 as pb

#: A track whose newest pose is this much older than the frame being sent is forgotten: the
#: server forgot it long before (its ``track_ttl_s``), and a ring must not grow with tracks a
#: client stopped sending without ending them.
FORGET_AFTER_S = 30.0

_TAKEN_IN = {pb.Error.CODE_WARMING_UP, pb.Error.CODE_SKIPPED}


class Rewarm:
    """Rings of ``ring_len`` accepted poses per track, and the poses of the frame in flight."""

    def __init__(self, ring_len: int = 40):
        self.ring_len = max(1, int(ring_len))
        self._rings: Dict[str, collections.deque] = {}
        self._sent: Dict[str, pb.TimedPose] = {}

    def prepare(self, frame: pb.TrackRequest, new_stream: bool) -> List[int]:
        """Readies ``frame``: forgets the tracks it ends and those long unseen, remembers its
        poses; on a new stream gives each observation without a history its track's ring and
        names no track ended. Returns how many history poses each observation carries."""
        for tid in frame.ended_track_ids:
            self._rings.pop(tid, None)
        if new_stream:
            del frame.ended_track_ids[:]
        if not math.isnan(frame.stamp):
            oldest = frame.stamp - FORGET_AFTER_S
            for tid in [t for t, r in self._rings.items() if r and r[-1].t < oldest]:
                del self._rings[tid]
        self._sent = {}
        history = []
        for o in frame.poses:
            ring = self._rings.setdefault(o.track_id, collections.deque())
            if new_stream and not o.history:
                o.history.extend(ring)
            history.append(len(o.history))
            pose = pb.TimedPose(t=frame.stamp, x=o.x, y=o.y)
            if o.HasField("yaw"):
                pose.yaw = o.yaw
            self._sent[o.track_id] = pose
        return history

    def answered(self, answer: pb.TrackResponse) -> None:
        """The answer to the frame prepared last: its poses that the server took in (predicted,
        warming up, skipped for a newer frame) join their rings; a frame refused whole adds none."""
        sent, self._sent = self._sent, {}
        if answer.HasField("frame_error"):
            return
        for r in answer.results:
            pose = sent.pop(r.track_id, None)
            kind = r.WhichOneof("result")
            taken = kind == "prediction" or (kind == "error" and r.error.code in _TAKEN_IN)
            ring = self._rings.get(r.track_id)
            if pose is None or not taken or ring is None:
                continue
            ring.append(pose)
            while len(ring) > self.ring_len:
                ring.popleft()

    def unanswered(self) -> None:
        """The frame prepared last got no answer: none of its poses is known to be taken in."""
        self._sent = {}

    def ring(self, track_id: str) -> List[pb.TimedPose]:
        return list(self._rings.get(track_id, ()))

    def tracks(self) -> int:
        return len(self._rings)
