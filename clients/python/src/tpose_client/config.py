"""Where the server is and how to reach it, checked before anything connects."""
from dataclasses import dataclass
from typing import Optional

import grpc

from .errors import ConfigError


@dataclass
class ClientConfig:
    """``server``: ``http://HOST:PORT`` or ``https://HOST:PORT`` (then ``tls_ca``, the CA's PEM
    file, is needed; ``tls_domain`` overrides the name checked on the certificate). ``token``:
    a bearer token (``authorization: Bearer …``). ``session_key``: sent as ``x-session-key`` so a
    session-sticky proxy keeps a robot on one replica."""

    server: str = "http://127.0.0.1:50051"
    tls_ca: Optional[str] = None
    tls_domain: Optional[str] = None
    token: Optional[str] = None
    session_key: Optional[str] = None
    connect_timeout_s: float = 5.0

    def target(self) -> str:
        for scheme in ("http://", "https://"):
            if self.server.startswith(scheme):
                rest = self.server[len(scheme):].rstrip("/")
                if not rest:
                    break
                return rest
        raise ConfigError(f"server `{self.server}`: must be http://HOST:PORT or https://HOST:PORT")

    def channel(self) -> grpc.Channel:
        """A channel to the server (nothing is sent until the first call)."""
        target = self.target()
        https = self.server.startswith("https://")
        if https and not self.tls_ca:
            raise ConfigError(f"server `{self.server}`: an https:// server needs tls_ca (the CA's PEM)")
        if self.tls_ca and not https:
            raise ConfigError(f"server `{self.server}`: tls_ca is set, so the address must be https://")
        if not https:
            return grpc.insecure_channel(target)
        try:
            with open(self.tls_ca, "rb") as f:
                pem = f.read()
        except OSError as e:
            raise ConfigError(f"tls_ca {self.tls_ca}: {e}") from e
        options = [("grpc.ssl_target_name_override", self.tls_domain)] if self.tls_domain else []
        return grpc.secure_channel(target, grpc.ssl_channel_credentials(root_certificates=pem), options)

    def metadata(self, stream: bool = False):
        """The call's metadata: the token, and on a Track stream the session key."""
        md = []
        for what, value in (("token", self.token), ("session_key", self.session_key)):
            if value is not None and (not value.strip().isascii() or "\n" in value.strip()):
                raise ConfigError(f"{what}: not a header value")
        if self.token is not None:
            md.append(("authorization", f"Bearer {self.token.strip()}"))
        if stream and self.session_key is not None:
            md.append(("x-session-key", self.session_key))
        return md
