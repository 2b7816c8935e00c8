"""The tpose.v1 Python stubs, generated from proto/ with grpcio-tools into a temporary folder.

`from tpose_stubs import pb, rpc` (tests/py on sys.path) gives the message and service modules;
every Python client and server of this repository uses this one generator.
"""
import os
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def _generate():
    out = tempfile.mkdtemp()
    subprocess.run(
        [sys.executable, "-m", "grpc_tools.protoc", "-I", os.path.join(ROOT, "proto"),
         f"--python_out={out}", f"--grpc_python_out={out}", "tpose/v1/tpose.proto"],
        check=True,
    )
    for d in ("tpose", "tpose/v1"):
        open(os.path.join(out, d, "__init__.py"), "a").close()
    sys.path.insert(0, out)
    from tpose.v1 import tpose_pb2, tpose_pb2_grpc  # noqa: E402
    return tpose_pb2, tpose_pb2_grpc


pb, rpc = _generate()
