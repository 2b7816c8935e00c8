"""One connection to a server: Predict, GetModelInfo, and Track streams with one frame in flight."""
import queue
from typing import Iterable, Optional

import grpc

from ._proto import tpose_pb2 as pb
from ._proto import tpose_pb2_grpc as rpc
from .config import ClientConfig
from .errors import TposeError
from .results import Prediction

_END = object()


class TrackStream:
    """A ``Track`` stream. The call starts when the first frame is queued, not before (some
    servers of the API send the response headers only with the first answer)."""

    def __init__(self, stub: rpc.PredictorStub, metadata):
        self._stub, self._metadata = stub, metadata
        self._frames: "queue.Queue" = queue.Queue(maxsize=2)
        self._answers = None

    def is_new(self) -> bool:
        """Whether no frame has gone out on this stream yet (the server knows none of its tracks)."""
        return self._answers is None

    def call(self, frame: pb.TrackRequest, timeout_s: Optional[float] = None) -> pb.TrackResponse:
        """Sends one frame and waits for its answer (grpc.RpcError if the stream fails)."""
        self._frames.put(frame)
        if self._answers is None:
            self._answers = self._stub.Track(self._requests(), metadata=self._metadata)
        try:
            return next(self._answers)
        except StopIteration:
            raise TposeError("the server ended the stream") from None

    def _requests(self) -> Iterable[pb.TrackRequest]:
        while True:
            f = self._frames.get()
            if f is _END:
                return
            yield f

    def close(self) -> None:
        """Ends the stream (the server forgets its tracks)."""
        if self._answers is not None:
            self._frames.put(_END)
            self._answers.cancel()


class Client:
    """A channel to a tpose server with the configuration's TLS, token and session key."""

    def __init__(self, config: ClientConfig):
        self.config = config
        self._channel = config.channel()
        self._stub = rpc.PredictorStub(self._channel)
        try:
            grpc.channel_ready_future(self._channel).result(timeout=config.connect_timeout_s)
        except grpc.FutureTimeoutError:
            self._channel.close()
            raise ConnectionError(
                f"{config.server}: not reachable within {config.connect_timeout_s} s") from None

    def predict(self, history, options: Optional[pb.PredictionOptions] = None,
                track_id: str = "") -> Prediction:
        """One prediction from a track's poses: ``(t, x, y)`` or ``(t, x, y, yaw)`` tuples or
        ``pb.TimedPose``, oldest first."""
        poses = [h if isinstance(h, pb.TimedPose) else pb.TimedPose(
            t=h[0], x=h[1], y=h[2], **({"yaw": h[3]} if len(h) > 3 else {})) for h in history]
        req = pb.PredictRequest(options=options, track_id=track_id, history=poses)
        r = self._stub.Predict(req, metadata=self.config.metadata())
        return Prediction.of(r.prediction)

    def model_info(self) -> pb.GetModelInfoResponse:
        return self._stub.GetModelInfo(pb.GetModelInfoRequest(), metadata=self.config.metadata())

    def track(self) -> TrackStream:
        return TrackStream(self._stub, self.config.metadata(stream=True))

    def close(self) -> None:
        self._channel.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
