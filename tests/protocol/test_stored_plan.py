"""The pinned protocol's plan read as plain JSON (`protocol.stored`, what `status` uses so it
starts without pydantic) equals the validated protocol's, or is None where it does not cover
the protocol (sweeps, another format version, a text without the dumped shape)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from evo0_eval.protocol import load_protocol
from evo0_eval.protocol.schema import SCHEMA_VERSION
from evo0_eval.protocol.stored import FORMAT_VERSION, plan_of, stored_plan
from tests.conftest import PROTOCOLS, SMALL, write

SHIPPED = sorted(p for p in PROTOCOLS.rglob("*.yaml") if "reference" not in p.parts)
VARIANTS = {
    "small": SMALL,
    "small-blind-off": SMALL + "blinding: false\n",
    "stopping-task": SMALL.replace(
        '    setup: "Can on sticker {initial}."\n',
        '    setup: "Can on sticker {initial}."\n    stopping: {rule: anytime, n_max: 2}\n',
    ),
    "stopping-none": SMALL + "stopping: {rule: none}\n",
    "levels": SMALL.replace(
        "  - {id: base, title: Base}\n",
        "  - id: base\n    title: Base\n    levels: [{id: a, title: A}, {id: b, title: B}]\n",
    ),
}


def _plans(loaded):
    return stored_plan(loaded.canonical_json), plan_of(loaded.protocol)


def test_the_reader_knows_the_schemas_format_version():
    assert FORMAT_VERSION == SCHEMA_VERSION


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(PROTOCOLS)))
def test_every_shipped_protocols_plan_is_the_validated_one(path: Path):
    loaded = load_protocol(path)
    plain, full = _plans(loaded)
    if loaded.protocol.sweeps:
        assert plain is None
    else:
        assert plain == full and plain.cells


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_variants_plan_is_the_validated_one(name, tmp_path):
    loaded = load_protocol(write(tmp_path / f"{name}.yaml", VARIANTS[name]))
    plain, full = _plans(loaded)
    assert plain == full
    assert plain.stopping is (name == "stopping-task")
    assert plain.blinding is (name != "small-blind-off")


@pytest.mark.parametrize(
    "text",
    [
        "",
        "[]",
        "{}",
        '{"schema_version": 2, "tasks": [], "policies": {"compare": []}}',
        '{"policies": {"compare": ["a"]}, "tasks": [{"id": "t"}]}',
        '{"policies": {"compare": ["a"]}, "tasks": [], "stopping": {"rule": "nope"}}',
    ],
)
def test_what_it_does_not_cover_is_none(text):
    assert stored_plan(text) is None


def test_a_sweep_is_left_to_the_validated_protocol():
    loaded = load_protocol(PROTOCOLS / "sim" / "sweep-horizon.yaml")
    doc = json.loads(loaded.canonical_json)
    assert doc["sweeps"] and stored_plan(loaded.canonical_json) is None
