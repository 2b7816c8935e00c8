"""tpose_client: a Python client for tpose, the T-Pose-LSTM people-prediction service.

    from tpose_client import Client, ClientConfig, Tracker, Frame

- :class:`ClientConfig`: where the server is, TLS (the CA's PEM), a bearer token, a session key.
- :class:`Client`: ``predict`` (one track's history), ``model_info``, ``track()`` (one stream).
- :class:`Tracker`: a robot's Track session across reconnects: each new stream's first frame
  carries the options and re-warms every track from its ring of poses the server took in.
- :class:`Prediction`: one track's answer as arrays (mean path, covariances, region radii).

The behaviour is the Rust client library's (``client/`` in the repository): the same re-warm
rule (only poses the server took in; tracks ended or unseen for 30 s forgotten) and the same
retryable codes.
"""
from ._proto import tpose_pb2 as pb
from ._proto import tpose_pb2_grpc as rpc
from .client import Client, TrackStream
from .config import ClientConfig
from .errors import ConfigError, TposeError, is_retryable
from .results import Answer, Prediction, TrackError
from .rewarm import FORGET_AFTER_S, Rewarm
from .tracker import Frame, Tracker, frames_of

#: The proto package this client speaks; the package's major version is its number.
PROTO_PACKAGE = "tpose.v1"

__all__ = [
    "Answer", "Client", "ClientConfig", "ConfigError", "FORGET_AFTER_S", "Frame", "PROTO_PACKAGE",
    "Prediction", "Rewarm", "TposeError", "TrackError", "TrackStream", "Tracker", "frames_of", "is_retryable",
    "pb", "rpc",
]
