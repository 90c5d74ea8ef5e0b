"""A policy server's metadata fingerprint: equal frames hash equal whatever the key order or
packer, any change of content changes it, and a checkpoint hash is read where named."""

from __future__ import annotations

import numpy as np

from evo0_eval.policies import wire
from evo0_eval.policies.identity import checkpoint_of, identify

META = {"policy_name": "pi0", "action_horizon": 10, "norm": np.arange(4, dtype=np.float32)}


def test_equal_metadata_is_one_fingerprint_whatever_the_order_or_packer():
    from openpi_client import msgpack_numpy

    reordered = dict(reversed(list(META.items())))
    frames = [wire.packb(META), msgpack_numpy.packb(reordered)]
    assert frames[0] != frames[1]  # the bytes differ ...
    prints = {identify(wire.unpackb(f)).fingerprint for f in frames}
    assert len(prints) == 1 and len(prints.pop()) == 64  # ... the identity does not


def test_any_change_of_content_changes_the_fingerprint():
    base = identify(META).fingerprint
    changed = [
        {**META, "action_horizon": 11},
        {**META, "action_horizon": 10.0},  # an int is not a float
        {**META, "norm": np.arange(4, dtype=np.float64)},  # same values, other dtype
        {**META, "norm": np.arange(1, 5, dtype=np.float32)},
        {**META, "extra": None},
        {k: v for k, v in META.items() if k != "norm"},
        {**META, "flag": True, "action_horizon": 1},
    ]
    prints = [identify(m).fingerprint for m in changed]
    assert base not in prints and len(set(prints)) == len(prints)
    assert identify({"x": float("nan")}) == identify({"x": float("nan")})


def test_a_checkpoint_hash_is_read_where_the_server_names_one():
    assert checkpoint_of(META) is None and identify(META).checkpoint is None
    assert checkpoint_of({**META, "checkpoint_sha256": " ab12 "}) == "ab12"
    assert checkpoint_of({"model_hash": b"\x01\xff"}) == "01ff"
    assert checkpoint_of({"checkpoint_hash": True, "ckpt_hash": "z"}) == "z"
    assert checkpoint_of(["not", "a", "map"]) is None
