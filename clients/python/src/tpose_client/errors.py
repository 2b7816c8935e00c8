"""Errors: a configuration that cannot work, and which gRPC failures are worth retrying."""
import grpc


class TposeError(Exception):
    """Any error of this client."""


class ConfigError(TposeError):
    """The configuration cannot work (checked before anything connects); retrying will not help."""


# The codes after which waiting and trying again may succeed: the Rust client's list.
_RETRYABLE = {
    grpc.StatusCode.UNAVAILABLE, grpc.StatusCode.INTERNAL, grpc.StatusCode.UNKNOWN,
    grpc.StatusCode.ABORTED, grpc.StatusCode.RESOURCE_EXHAUSTED, grpc.StatusCode.CANCELLED,
    grpc.StatusCode.DEADLINE_EXCEEDED,
}


def is_retryable(error: BaseException) -> bool:
    """Whether a caller should wait and try again after ``error``."""
    if isinstance(error, ConfigError):
        return False
    if isinstance(error, grpc.RpcError):
        return error.code() in _RETRYABLE
    return isinstance(error, (ConnectionError, TimeoutError))
