"""The generated cadp.v1 stubs (built by CMake into cadp_client/_gen, never committed).

protoc's Python output imports its siblings as top-level `cadp.v1.*` modules, so the generated
folder goes on sys.path once, here; the rest of the package imports the stubs from this module.
"""
import os
import sys

_GEN = os.path.join(os.path.dirname(os.path.abspath(__file__)), "_gen")
if not os.path.isdir(os.path.join(_GEN, "cadp", "v1")):
    raise ImportError(
        "cadp_client's gRPC stubs are missing (%s). Run scripts/setup (or build the CMake target "
        "cadp_python_stubs) to generate them." % _GEN)
if _GEN not in sys.path:
    sys.path.insert(0, _GEN)

from cadp.v1 import environment_pb2, environment_pb2_grpc  # noqa: E402
from cadp.v1 import policy_pb2, policy_pb2_grpc  # noqa: E402
from cadp.v1 import tensor_pb2  # noqa: E402
from cadp.v1 import training_pb2, training_pb2_grpc  # noqa: E402
import health_pb2  # noqa: E402
import health_pb2_grpc  # noqa: E402
import reflection_pb2  # noqa: E402
import reflection_pb2_grpc  # noqa: E402

__all__ = [
    "environment_pb2", "environment_pb2_grpc", "policy_pb2", "policy_pb2_grpc", "tensor_pb2",
    "training_pb2", "training_pb2_grpc", "health_pb2", "health_pb2_grpc", "reflection_pb2",
    "reflection_pb2_grpc",
]
