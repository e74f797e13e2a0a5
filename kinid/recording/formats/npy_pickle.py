"""Unpickling ``.npy`` recordings without running code from the file.

``np.save(path, {"body": poses})`` writes a pickle of a dict of arrays. ``np.load(...,
allow_pickle=True)`` would hand that pickle to :mod:`pickle`, which runs whatever callables the
file names and lets NumPy rebuild arrays from unchecked bytes (a damaged file can crash the
interpreter). :func:`read_npy_dict` instead unpickles with an unpickler that knows only the few
NumPy names a pickled array refers to (``_reconstruct``, ``ndarray``, ``dtype``, ``scalar``,
``_frombuffer``), each replaced by an inert stand-in, and then rebuilds every array itself after
checking its shape, type and byte count. Plain Python containers and numbers pass as they are;
any other global the pickle names is refused.
"""

from __future__ import annotations

import io
import math
import pickle
from pathlib import Path

import numpy as np

from kinid.errors import DataError

__all__ = ["read_npy_dict"]

_NUMPY_MODULES = ("numpy.core.multiarray", "numpy._core.multiarray")
_NUMERIC_MODULES = ("numpy.core.numeric", "numpy._core.numeric")
_KINDS = "biufcUSO"  # bool, integers, floats, complex, text, bytes, objects
_MAX_DIMENSIONS = 64


class _Dtype:
    """Stand-in for a pickled ``numpy.dtype``: its constructor arguments and state."""

    def __init__(self, spec: object = None, align: object = False, copy: object = True) -> None:
        self.spec = spec
        self.state: object = None

    def __setstate__(self, state: object) -> None:
        self.state = state


class _Array:
    """Stand-in for a pickled ``numpy.ndarray``: its ``(version, shape, dtype, fortran, data)``."""

    def __init__(self, state: object = None) -> None:
        self.state = state

    def __setstate__(self, state: object) -> None:
        self.state = state


def _reconstruct(cls: object, shape: object = None, typecode: object = None) -> _Array:
    if cls is not _Array:
        raise pickle.UnpicklingError("_reconstruct of something that is not an ndarray")
    return _Array()


def _scalar(dtype: object, data: object = None) -> _Array:
    return _Array((1, (), dtype, False, data))


def _frombuffer(buffer: object, dtype: object, shape: object, order: object) -> _Array:
    raw = bytes(buffer) if isinstance(buffer, (bytes, bytearray, memoryview)) else buffer
    return _Array((1, shape, dtype, order == "F", raw))


class _Unpickler(pickle.Unpickler):
    """Resolves only the names a pickled NumPy array uses, to the stand-ins above."""

    def find_class(self, module: str, name: str) -> object:
        if module == "numpy" and name == "ndarray":
            return _Array
        if module == "numpy" and name == "dtype":
            return _Dtype
        if module in _NUMPY_MODULES and name == "_reconstruct":
            return _reconstruct
        if module in _NUMPY_MODULES and name == "scalar":
            return _scalar
        if module in _NUMERIC_MODULES and name == "_frombuffer":
            return _frombuffer
        raise pickle.UnpicklingError(
            f"the pickle refers to {module}.{name}; only NumPy arrays, numbers, strings and "
            "plain containers are read"
        )


def _dtype(pickled: object) -> np.dtype:
    if not isinstance(pickled, _Dtype) or not isinstance(pickled.spec, str):
        raise ValueError("an array without a valid dtype")
    spec = pickled.spec
    if not spec or spec[0] not in _KINDS:
        raise ValueError(f"unsupported array dtype {spec[:20]!r}")
    dtype = np.dtype(spec)
    state = pickled.state
    if state is not None:
        if not isinstance(state, tuple) or len(state) < 6:
            raise ValueError(f"a damaged state for dtype {spec!r}")
        order, subarray, names, fields, size = state[1:6]
        if subarray is not None or names is not None or fields is not None:
            raise ValueError("structured or sub-array dtypes are not read")
        if dtype.kind in "US" and isinstance(size, int) and size > 0:
            dtype = np.dtype(f"{dtype.kind}{size // (4 if dtype.kind == 'U' else 1)}")
        if order in ("<", ">"):
            dtype = dtype.newbyteorder(order)
    return dtype


def _array(pickled: _Array, depth: int) -> np.ndarray:
    state = pickled.state
    if not isinstance(state, tuple) or len(state) != 5:
        raise ValueError("a damaged array state")
    _, shape, dtype_state, fortran, data = state
    if (
        not isinstance(shape, tuple)
        or len(shape) > _MAX_DIMENSIONS
        or not all(isinstance(n, int) and n >= 0 for n in shape)
    ):
        raise ValueError(f"an invalid array shape {str(shape)[:60]}")
    dtype = _dtype(dtype_state)
    order = "F" if fortran else "C"
    count = math.prod(shape)
    if dtype.kind == "O":
        if not isinstance(data, list) or len(data) != count:
            raise ValueError(f"an object array of shape {shape} without its {count} items")
        out = np.empty(count, dtype=object)
        for index, item in enumerate(data):
            out[index] = _rebuild(item, depth + 1)
        return out.reshape(shape, order=order)
    if not isinstance(data, (bytes, bytearray)):
        raise ValueError(f"a {dtype} array of shape {shape} without its data")
    if len(data) != count * dtype.itemsize:
        raise ValueError(
            f"a {dtype} array of shape {shape} needs {count * dtype.itemsize} bytes; the file "
            f"holds {len(data)}"
        )
    if count == 0:
        return np.empty(shape, dtype=dtype)
    flat = np.frombuffer(bytes(data), dtype=dtype, count=count)
    return flat.reshape(shape, order=order).copy()


def _rebuild(value: object, depth: int = 0) -> object:
    """``value`` with every stand-in replaced by a checked NumPy array (or dtype)."""
    if depth > 100:
        raise ValueError("the pickle nests too deeply")
    if isinstance(value, _Array):
        return _array(value, depth)
    if isinstance(value, _Dtype):
        return _dtype(value)
    if isinstance(value, dict):
        return {key: _rebuild(item, depth + 1) for key, item in value.items()}
    if isinstance(value, list):
        return [_rebuild(item, depth + 1) for item in value]
    if isinstance(value, tuple):
        return tuple(_rebuild(item, depth + 1) for item in value)
    return value


def read_npy_dict(data: bytes, path: Path) -> dict:
    """The dict pickled in an ``.npy`` file's bytes (or in a bare pickle), arrays rebuilt.

    ``np.save(path, {"body": poses})`` writes a 0-d object array holding the dict; it is
    unwrapped.

    Raises:
        DataError: A damaged header or pickle, a name the pickle refers to other than NumPy's
            array helpers, an array whose data does not fit its shape and type, or content that
            is not a dict (naming what it is).
    """
    handle = io.BytesIO(data)
    try:
        if data.startswith(b"\x93NUMPY"):
            version = np.lib.format.read_magic(handle)
            if version == (1, 0):
                shape, _, dtype = np.lib.format.read_array_header_1_0(handle)
            else:
                shape, _, dtype = np.lib.format.read_array_header_2_0(handle)
            if not dtype.hasobject:  # a plain array: say what it is without reading it
                raise _not_a_dict(f"{dtype} array of shape {shape}", path)
        content = _rebuild(_Unpickler(handle).load())
    except DataError:
        raise
    except Exception as exc:  # random bytes make pickle raise anything
        raise DataError(
            f"cannot read as a pickled .npy dict ({type(exc).__name__}: {exc})", path=path
        ) from exc
    if isinstance(content, np.ndarray) and content.dtype == object and content.shape == ():
        content = content.item()
    if not isinstance(content, dict):
        raise _not_a_dict(
            f"{content.dtype} array of shape {content.shape}"
            if isinstance(content, np.ndarray)
            else f"pickled {type(content).__name__}",
            path,
        )
    return content


def _not_a_dict(what: str, path: Path) -> DataError:
    return DataError(
        f"holds a {what}, not a dict of body name → (frames, 4, 4) poses (as "
        "np.save(path, {'body': poses}) writes)",
        path=path,
    )
