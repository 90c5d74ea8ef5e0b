"""openpi's wire format: msgpack with numpy arrays and scalars as tagged maps.

Policy servers built on openpi (and the Evo labs' servers, which reuse it) exchange one
binary msgpack frame per message. Arrays travel as
``{b"__ndarray__": True, b"data": raw bytes, b"dtype": dtype.str, b"shape": [...]}`` and numpy
scalars as ``{b"__npgeneric__": True, b"data": the Python value, b"dtype": dtype.str}``; the
marker keys are msgpack *bytes* so they can never collide with the str keys of real data.
Object, void (structured) and complex dtypes are refused: the first would need pickle, the
others have no portable meaning on the other end. Written against the format rather than
imported from ``openpi-client``, whose wheel pins numpy < 2.
"""

from __future__ import annotations

from typing import Any

import msgpack
import numpy as np

REFUSED_KINDS = {"O": "object", "V": "void (structured)", "c": "complex"}
_ARRAY = b"__ndarray__"
_SCALAR = b"__npgeneric__"


class WireError(ValueError):
    """A message that cannot be encoded, or bytes that are not a valid message."""


def _check_dtype(dtype: np.dtype, what: str) -> None:
    if dtype.kind in REFUSED_KINDS:
        raise WireError(
            f"{what} has {REFUSED_KINDS[dtype.kind]} dtype {dtype.str!r}, which the wire format refuses"
        )


def _encode(obj: Any) -> Any:
    """msgpack ``default`` hook: called for anything msgpack cannot pack natively."""
    if isinstance(obj, np.ndarray):
        _check_dtype(obj.dtype, "array")
        return {
            _ARRAY: True,
            b"data": obj.tobytes(),
            b"dtype": obj.dtype.str,
            b"shape": list(obj.shape),
        }
    if isinstance(obj, np.generic):
        _check_dtype(obj.dtype, "scalar")
        value = obj.item()
        if not isinstance(value, bool | int | float | str | bytes):
            raise WireError(
                f"numpy scalar of dtype {obj.dtype.str!r} has no msgpack value ({type(value).__name__})"
            )
        return {_SCALAR: True, b"data": value, b"dtype": obj.dtype.str}
    raise WireError(f"cannot encode a {type(obj).__module__}.{type(obj).__qualname__} on the wire")


def _field(obj: dict, name: str) -> Any:
    """A field of a tagged map, under a bytes key (the format) or a str key (older writers)."""
    for key in (name.encode(), name):
        if key in obj:
            return obj[key]
    raise WireError(f"tagged numpy map lacks its {name!r} field")


def _parse_dtype(obj: dict, what: str) -> np.dtype:
    raw = _field(obj, "dtype")
    try:
        dtype = np.dtype(raw.decode() if isinstance(raw, bytes) else raw)
    except TypeError as exc:
        raise WireError(f"{what} has an unreadable dtype {raw!r}") from exc
    _check_dtype(dtype, what)
    return dtype


def _decode_array(obj: dict) -> np.ndarray:
    dtype = _parse_dtype(obj, "array")
    data, shape = _field(obj, "data"), _field(obj, "shape")
    if not isinstance(data, bytes):
        raise WireError(f"array data must be bytes, got {type(data).__name__}")
    if not isinstance(shape, list | tuple) or not all(isinstance(n, int) and n >= 0 for n in shape):
        raise WireError(f"array shape must be a list of non-negative ints, got {shape!r}")
    expected = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
    if len(data) != expected:
        raise WireError(
            f"array of shape {list(shape)} and dtype {dtype.str!r} needs {expected} bytes, got {len(data)}"
        )
    # A read-only view on the frame's bytes: no copy for large images.
    return np.frombuffer(data, dtype=dtype).reshape(shape)


def _decode_scalar(obj: dict) -> np.generic:
    dtype = _parse_dtype(obj, "scalar")
    try:
        return dtype.type(_field(obj, "data"))
    except (TypeError, ValueError, OverflowError) as exc:
        raise WireError(
            f"scalar of dtype {dtype.str!r} cannot hold {_field(obj, 'data')!r}"
        ) from exc


def _decode(obj: dict) -> Any:
    """msgpack ``object_hook``: turn tagged maps back into numpy values."""
    if _ARRAY in obj or "__ndarray__" in obj:
        return _decode_array(obj)
    if _SCALAR in obj or "__npgeneric__" in obj:
        return _decode_scalar(obj)
    return obj


def packb(obj: Any) -> bytes:
    """Encode one message (dicts, lists, str, numbers, bytes, numpy arrays and scalars)."""
    try:
        return msgpack.packb(obj, default=_encode, use_bin_type=True)
    except WireError:
        raise
    except (TypeError, ValueError, OverflowError) as exc:
        raise WireError(f"cannot encode message: {exc}") from exc


def unpackb(data: bytes) -> Any:
    """Decode one message; anything malformed raises WireError with a one-line reason."""
    try:
        return msgpack.unpackb(data, object_hook=_decode, raw=False)
    except WireError:
        raise
    except (ValueError, TypeError, msgpack.UnpackException) as exc:
        raise WireError(f"malformed msgpack message: {str(exc) or type(exc).__name__}") from exc
