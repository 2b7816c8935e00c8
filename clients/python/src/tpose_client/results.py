"""Answers as arrays: a track's mean path, covariances and region radii."""
from dataclasses import dataclass, field
from typing import Dict, Optional

import numpy as np

from ._proto import tpose_pb2 as pb


@dataclass
class Prediction:
    """One track's prediction, one row per predicted step.

    ``t`` (n,) the steps' times; ``mean`` (n, 2) the served mean (x, y); ``yaw`` (n,);
    ``cov`` (n, 2, 2) the position covariance; ``yaw_spread`` (n,); ``radius_1sigma`` and
    ``radius_2sigma`` (n,) the regions' Mahalanobis radii under ``cov`` (served: calibrated
    online where the server does); ``samples`` (K, n, 2) the sampled trajectories when asked
    for (``return_samples``), else (0, n, 2)."""

    model: str
    model_version: str
    dt: float
    t: np.ndarray
    mean: np.ndarray
    yaw: np.ndarray
    cov: np.ndarray
    yaw_spread: np.ndarray
    radius_1sigma: np.ndarray
    radius_2sigma: np.ndarray
    samples: np.ndarray
    observed_steps: int
    online_scope: str
    #: The message as the server sent it (weights and scales of the online correction, …).
    message: pb.Prediction = field(repr=False)

    @staticmethod
    def of(p: pb.Prediction) -> "Prediction":
        s = p.steps
        n = len(s)
        col = lambda f: np.fromiter((f(x) for x in s), dtype=np.float64, count=n)  # noqa: E731
        cov = np.empty((n, 2, 2))
        cov[:, 0, 0] = col(lambda x: x.cov_xx)
        cov[:, 0, 1] = cov[:, 1, 0] = col(lambda x: x.cov_xy)
        cov[:, 1, 1] = col(lambda x: x.cov_yy)
        samples = np.array([[(q.x, q.y) for q in tr.poses] for tr in p.samples], dtype=np.float64)
        return Prediction(
            model=p.model, model_version=p.model_version, dt=p.dt,
            t=col(lambda x: x.t), mean=np.stack([col(lambda x: x.x), col(lambda x: x.y)], axis=1),
            yaw=col(lambda x: x.yaw), cov=cov, yaw_spread=col(lambda x: x.yaw_spread),
            radius_1sigma=col(lambda x: x.region_radius_1sigma),
            radius_2sigma=col(lambda x: x.region_radius_2sigma),
            samples=samples.reshape(len(p.samples), n, 2) if len(p.samples) else np.zeros((0, n, 2)),
            observed_steps=p.observed_steps, online_scope=p.online_scope, message=p,
        )

    def inside(self, step: int, x: float, y: float, region: str = "2sigma") -> bool:
        """Whether (x, y) lies inside step ``step``'s (0-based) region."""
        d = np.array([x, y]) - self.mean[step]
        m2 = float(d @ np.linalg.solve(self.cov[step], d))
        r = self.radius_2sigma[step] if region == "2sigma" else self.radius_1sigma[step]
        return m2 <= r * r


@dataclass
class TrackError:
    """A track the server answered with an error instead of a prediction."""

    code: int
    name: str
    message: str


@dataclass
class Answer:
    """The server's answer to one frame: each track's prediction or error, the frame's error if
    it was refused whole, and what the client sent with it."""

    response: pb.TrackResponse
    predictions: Dict[str, Prediction]
    errors: Dict[str, TrackError]
    frame_error: Optional[TrackError]
    #: The frame opened a new stream (the first, or one after a reconnect).
    new_stream: bool
    #: How many history poses each track's observation carried (re-warm after a reconnect).
    history: Dict[str, int]

    @staticmethod
    def of(r: pb.TrackResponse, new_stream: bool, history: Dict[str, int]) -> "Answer":
        def err(e):
            return TrackError(code=e.code, name=pb.Error.Code.Name(e.code), message=e.message)

        preds, errs = {}, {}
        for x in r.results:
            if x.WhichOneof("result") == "prediction":
                preds[x.track_id] = Prediction.of(x.prediction)
            elif x.WhichOneof("result") == "error":
                errs[x.track_id] = err(x.error)
        fe = err(r.frame_error) if r.HasField("frame_error") else None
        return Answer(r, preds, errs, fe, new_stream, history)
