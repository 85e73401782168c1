"""numpy <-> cadp.v1.Tensor (row-major, little-endian bytes or readable values)."""
from typing import Sequence

import numpy as np

from cadp_client._proto import tensor_pb2

_DTYPES = {
    tensor_pb2.DTYPE_FLOAT32: np.dtype("<f4"),
    tensor_pb2.DTYPE_INT32: np.dtype("<i4"),
    tensor_pb2.DTYPE_UINT8: np.dtype("u1"),
}
_PROTO_DTYPES = {np.dtype("<f4"): tensor_pb2.DTYPE_FLOAT32, np.dtype("<i4"): tensor_pb2.DTYPE_INT32,
                 np.dtype("u1"): tensor_pb2.DTYPE_UINT8}


def to_numpy(tensor: "tensor_pb2.Tensor") -> np.ndarray:
    """Decodes a Tensor in either encoding into a numpy array of its shape and dtype.

    >>> to_numpy(from_numpy(np.zeros((2, 3), np.float32))).shape
    (2, 3)
    """
    if tensor.dtype not in _DTYPES:
        raise ValueError("tensor has no valid dtype (%d)" % tensor.dtype)
    dtype = _DTYPES[tensor.dtype]
    shape = tuple(int(d) for d in tensor.shape)
    which = tensor.WhichOneof("payload")
    if which == "float_values":
        array = np.asarray(tensor.float_values.values, dtype=dtype)
    elif which == "int32_values":
        array = np.asarray(tensor.int32_values.values, dtype=dtype)
    else:
        array = np.frombuffer(tensor.data, dtype=dtype)
    return array.reshape(shape)


def from_numpy(array, dtype=np.float32, shape: Sequence[int] = None) -> "tensor_pb2.Tensor":
    """Encodes an array as a Tensor with raw bytes (the fast encoding)."""
    target = np.dtype(dtype).newbyteorder("<") if np.dtype(dtype).itemsize > 1 else np.dtype(dtype)
    array = np.ascontiguousarray(np.asarray(array).astype(target, copy=False))
    if shape is not None:
        array = array.reshape(shape)
    return tensor_pb2.Tensor(dtype=_PROTO_DTYPES[target], shape=list(array.shape),
                             data=array.tobytes())
