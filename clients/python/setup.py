"""Generates the tpose.v1 stubs into the package when it is built (`pip wheel clients/python`)."""
import os
import subprocess
import sys

from setuptools import setup

HERE = os.path.dirname(os.path.abspath(__file__))
PROTO = os.path.join(HERE, "..", "..", "proto")
OUT = os.path.join(HERE, "src", "tpose_client", "_proto")


def generate():
    """tpose/v1/tpose.proto → tpose_client/_proto/tpose_pb2{,_grpc}.py, imports made package-relative."""
    os.makedirs(OUT, exist_ok=True)
    subprocess.run(
        [sys.executable, "-m", "grpc_tools.protoc", "-I", PROTO, f"--python_out={OUT}",
         f"--grpc_python_out={OUT}", "tpose/v1/tpose.proto"],
        check=True,
    )
    gen = os.path.join(OUT, "tpose", "v1")
    for name in ("tpose_pb2.py", "tpose_pb2_grpc.py"):
        with open(os.path.join(gen, name)) as f:
            text = f.read()
        text = text.replace("from tpose.v1 import tpose_pb2", "from . import tpose_pb2")
        with open(os.path.join(OUT, name), "w") as f:
            f.write(text)
    with open(os.path.join(OUT, "__init__.py"), "w") as f:
        f.write('"""Generated from proto/tpose/v1/tpose.proto at build time; do not edit."""\n')
    for d in (gen, os.path.dirname(gen)):
        for name in os.listdir(d):
            p = os.path.join(d, name)
            if os.path.isfile(p):
                os.remove(p)
        os.rmdir(d)


# Before setup(): setuptools checks that every listed package's folder exists.
generate()
setup()
