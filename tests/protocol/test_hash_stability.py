"""The shipped protocols hash exactly as when campaigns were first pinned with them: a new
schema key that leaks into the canonical JSON while unset (e.g. `stopping: null`) would make
every recorded campaign refuse to resume ("protocol changed since campaign N")."""

from __future__ import annotations

import pytest

from evo0_eval.protocol.loader import load_protocol
from tests.conftest import PROTOCOLS

PINNED = {
    "realworld.yaml": "48095aa0807edd23c82f41f1ad4187814ded34320fa06f5583d85e4dcf02b9d6",
    "robustness.yaml": "bbbc30633d09b64af0e4bdb89cfad2b80000f4ecfc610a8ded985d55baa48fe8",
    "sim/realworld.yaml": "0b25914aa99f6cc6684aa19c296cbd51637329df287fed847262891108e90260",
    "sim/robustness.yaml": "49787676f109461810e82d772180cad4793d01612328582d3062078c7e106110",
    "sim/smoke.yaml": "a510f63c5a413f53e5b3d2761cc5a19cf02db414998f4dfa4b13e28a78348430",
    # version "2" of the two sweeps: rebound from scripted test doubles to the learned
    # stand-ins (the can task, base + a 20 mm target shift, 50 trials), so campaigns of
    # version 1 rightly refuse to resume under them; pinned from here on.
    "sim/sweep-horizon.yaml": "bbaa8409a754b48bd2dcc29d6d63efc343d30aa9b6a61fc1886cdccf443f8be8",
    "sim/sweep-checkpoint.yaml": "d5a64034c372f6b2100a67d802a51d4fad5c2fc445ef3335619933b572bce21e",
}


@pytest.mark.parametrize("name", sorted(PINNED))
def test_shipped_protocol_hash_is_unchanged(name):
    assert load_protocol(PROTOCOLS / name).sha256 == PINNED[name]


def test_a_declared_stopping_block_does_change_the_hash(tmp_path):
    text = (PROTOCOLS / "realworld.yaml").read_text()
    (tmp_path / "p.yaml").write_text(text + "\nstopping: {rule: anytime, n_max: 10}\n")
    assert load_protocol(tmp_path / "p.yaml").sha256 != PINNED["realworld.yaml"]
