"""openpi's msgpack-numpy wire format: exact layout, round trips, refusals."""

from __future__ import annotations

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from evo0_eval.policies import wire

ALLOWED_DTYPES = [
    "?",
    "i1",
    "<i2",
    "<i4",
    "<i8",
    ">i4",
    "u1",
    "<u2",
    "<u4",
    "<u8",
    "<f2",
    "<f4",
    "<f8",
    ">f8",
    "S1",
    "S7",
    "<U1",
    "<U5",
    "<M8[ns]",
    "<M8[D]",
    "<m8[s]",
]


@pytest.mark.parametrize("dtype", ALLOWED_DTYPES)
def test_array_round_trip_every_allowed_kind(dtype):
    rng = np.random.default_rng(0)
    raw = rng.integers(0, 120, size=(3, 4))
    arr = (raw.astype(str) if np.dtype(dtype).kind in "SU" else raw).astype(dtype)
    back = wire.unpackb(wire.packb({"x": arr}))["x"]
    assert isinstance(back, np.ndarray)
    assert back.dtype == arr.dtype and back.shape == arr.shape
    np.testing.assert_array_equal(back, arr)


@given(
    hnp.arrays(
        dtype=st.sampled_from(["?", "<i8", "u1", "<f4", "<f8", "<U3", "S2"]),
        shape=hnp.array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=4),
    )
)
@settings(max_examples=60, deadline=None)
def test_array_round_trip_any_shape(arr):
    back = wire.unpackb(wire.packb([arr]))[0]
    assert back.dtype == arr.dtype and back.shape == arr.shape
    np.testing.assert_array_equal(back, arr)


def test_non_contiguous_and_fortran_arrays_keep_their_values():
    base = np.arange(24, dtype=np.int32).reshape(4, 6)
    for arr in (base[:, ::2], base.T, np.asfortranarray(base)):
        np.testing.assert_array_equal(wire.unpackb(wire.packb(arr)), arr)


@pytest.mark.parametrize(
    "scalar",
    [
        np.bool_(True),
        np.int8(-3),
        np.int64(-(2**63)),
        np.uint64(2**64 - 1),
        np.uint16(7),
        np.float16(1.5),
        np.float32(0.1),
    ],
)
def test_numpy_scalar_round_trip(scalar):
    back = wire.unpackb(wire.packb({"s": scalar}))["s"]
    assert type(back) is type(scalar) and back == scalar


def test_scalars_that_subclass_python_types_travel_natively_as_openpi_does():
    # msgpack packs subclasses of float/str/bytes as the base type without calling the hook.
    back = wire.unpackb(wire.packb([np.float64(2.5), np.str_("hi"), np.bytes_(b"x")]))
    assert back == [2.5, "hi", b"x"]


def test_exact_layout_uses_bytes_marker_keys():
    arr = np.array([[1, 2, 3]], dtype="<u2")
    raw = msgpack.unpackb(wire.packb({"a": arr, "s": np.int16(5)}), raw=False)
    assert raw["a"] == {
        b"__ndarray__": True,
        b"data": arr.tobytes(),
        b"dtype": "<u2",
        b"shape": [1, 3],
    }
    assert raw["s"] == {b"__npgeneric__": True, b"data": 5, b"dtype": "<i2"}


def test_reads_maps_written_by_another_msgpack_writer():
    frame = msgpack.packb(
        {
            "actions": {
                b"__ndarray__": True,
                b"data": np.ones(6, "<f4").tobytes(),
                b"dtype": "<f4",
                b"shape": (2, 3),
            }
        },
        use_bin_type=True,
    )
    np.testing.assert_array_equal(wire.unpackb(frame)["actions"], np.ones((2, 3), np.float32))


def test_nested_messages_and_plain_values_survive():
    msg = {
        "prompt": "pick the can",
        "n": 3,
        "ok": None,
        "nested": {"l": [np.zeros(2), 1.5, b"raw"]},
    }
    back = wire.unpackb(wire.packb(msg))
    assert back["prompt"] == "pick the can" and back["n"] == 3 and back["ok"] is None
    np.testing.assert_array_equal(back["nested"]["l"][0], np.zeros(2))
    assert back["nested"]["l"][1:] == [1.5, b"raw"]


@pytest.mark.parametrize(
    "value, kind",
    [
        (np.array([1 + 2j]), "complex"),
        (np.complex64(1), "complex"),
        (np.array([None, 1], dtype=object), "object"),
        (np.zeros(2, dtype=[("x", "<f4"), ("y", "<i4")]), "void"),
        (np.void(b"ab"), "void"),
    ],
)
def test_refuses_object_void_and_complex(value, kind):
    with pytest.raises(wire.WireError, match=kind):
        wire.packb({"x": value})


@pytest.mark.parametrize("dtype, kind", [("|O", "object"), ("<c8", "complex"), ("|V4", "void")])
def test_refuses_incoming_object_void_and_complex(dtype, kind):
    frame = msgpack.packb(
        {b"__ndarray__": True, b"data": b"\0" * 8, b"dtype": dtype, b"shape": [1]}
    )
    with pytest.raises(wire.WireError, match=kind):
        wire.unpackb(frame)


def test_refuses_other_python_objects():
    with pytest.raises(wire.WireError, match="set"):
        wire.packb({"x": {1, 2}})


@pytest.mark.parametrize(
    "frame, reason",
    [
        (b"\xc1", "malformed"),
        (wire.packb({"a": np.zeros(3)})[:-3], "malformed"),
        (
            msgpack.packb({b"__ndarray__": True, b"data": b"123", b"dtype": "<f4", b"shape": [1]}),
            "needs 4 bytes",
        ),
        (
            msgpack.packb({b"__ndarray__": True, b"data": b"", b"dtype": "nope", b"shape": [0]}),
            "dtype",
        ),
        (
            msgpack.packb({b"__ndarray__": True, b"data": b"", b"dtype": "<f4", b"shape": [-1]}),
            "shape",
        ),
        (msgpack.packb({b"__ndarray__": True, b"dtype": "<f4", b"shape": [0]}), "data"),
    ],
)
def test_malformed_frames_raise_wire_error(frame, reason):
    with pytest.raises(wire.WireError, match=reason):
        wire.unpackb(frame)
