"""The protocol's `safety:` block: each mistake is one located line, the JSON Schema shows
the block, and a protocol without one hashes as before (campaigns keep resuming)."""

from __future__ import annotations

import json

import pytest

from evo0_eval.protocol.loader import load_protocol
from tests.conftest import PROTOCOLS, cli, write

HEAD = """\
name: s
version: 1
policies: {baseline: a, compare: [b]}
tasks:
  - {id: t, title: T, instruction: go, trials: 1}
safety:
"""
GOOD = """\
  on_violation: clamp
  max_chunk: 10
  action_horizon: 8
  control_hz: 15
  hold: last
  dims:
    - {name: x, min: -0.5, max: 0.5, max_step: 0.05}
    - {name: y, min: -0.5, max: 0.5, max_step: 0.05}
    - {name: z, min: 0.0, max: 0.8}
    - {name: grip}
  end_effector: {position: [0, 1, 2], min: [-0.4, -0.4, 0.05], max: [0.4, 0.4, 0.7], max_rate: 0.5}
"""


BAD = {
    "min above max": (
        "  dims:\n    - {min: 1, max: 0}\n",
        "p.yaml:8:7: safety.dims[0]: min (1) is above max (0)",
    ),
    "unknown key": (
        "  dims:\n    - {max_stepp: 0.1}\n",
        "p.yaml:8:8: unknown key 'max_stepp' in safety.dims[0] (did you mean 'max_step'?)",
    ),
    "bad mode": (
        "  on_violation: halt\n  dims: [{}]\n",
        "p.yaml:7:17: safety.on_violation: Input should be 'clamp', 'hold' or 'stop'",
    ),
    "no dims": ("  on_violation: stop\n", "p.yaml:7:3: safety.dims: required key is missing"),
    "nan limit": ("  dims:\n    - {max: .nan}\n", "p.yaml:8:13: safety.dims[0].max:"),
    "rate without hz": (
        "  dims: [{}, {}, {}]\n  end_effector: {position: [0, 1, 2], max_rate: 1}\n",
        "safety: end_effector.max_rate needs control_hz (steps per second)",
    ),
    "column out of range": (
        "  dims: [{}, {}]\n  end_effector: {position: [0, 1, 2]}\n",
        "safety: end_effector.position names column 2, but dims declares 2 column(s)",
    ),
    "horizon over chunk": (
        "  max_chunk: 4\n  action_horizon: 8\n  dims: [{}]\n",
        "safety: action_horizon (8) is above max_chunk (4)",
    ),
    "negative step": (
        "  dims:\n    - {max_step: -1}\n",
        "safety.dims[0].max_step: Input should be greater than 0",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_each_mistake_is_one_located_line_and_nothing_is_written(tmp_path, case):
    body, expected = BAD[case]
    path = write(tmp_path / "p.yaml", HEAD + body)
    r = cli("validate", str(path))
    assert r.returncode != 0 and "Traceback" not in r.stderr
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert expected in lines[0] and lines[0].startswith(str(tmp_path))


def test_a_full_block_validates_and_the_schema_shows_it(tmp_path):
    loaded = load_protocol(write(tmp_path / "p.yaml", HEAD + GOOD))
    spec = loaded.protocol.safety
    assert (
        spec.on_violation == "clamp" and len(spec.dims) == 4 and spec.end_effector.max_rate == 0.5
    )
    r = cli("schema")
    doc = json.loads(r.stdout)
    assert "safety" in doc["properties"]
    props = doc["$defs"]["Safety"]["properties"]
    assert {"dims", "on_violation", "max_chunk", "end_effector", "hold"} <= set(props)
    assert doc["$defs"]["SafetyDim"]["properties"].keys() >= {"min", "max", "max_step"}


def test_the_block_is_part_of_the_hash_and_its_absence_changes_nothing(tmp_path):
    from tests.protocol.test_hash_stability import PINNED

    text = (PROTOCOLS / "realworld.yaml").read_text()
    assert load_protocol(PROTOCOLS / "realworld.yaml").sha256 == PINNED["realworld.yaml"]
    with_block = write(tmp_path / "p.yaml", text + "\nsafety:\n  dims: [{min: -1, max: 1}]\n")
    assert load_protocol(with_block).sha256 != PINNED["realworld.yaml"]
