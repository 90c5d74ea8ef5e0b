"""CellKey names a cell everywhere; Protocol.cell looks it up (built once, kept out of
equality and the JSON)."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import pytest

from evo0_eval.protocol.loader import load_protocol
from evo0_eval.protocol.schema import CellKey

ROOT = Path(__file__).resolve().parents[2]


def test_cell_lookup_by_key_and_by_plain_tuple():
    p = load_protocol(ROOT / "protocols" / "robustness.yaml").protocol
    first = p.cells()[0]
    assert isinstance(first.key, CellKey) and first.key == tuple(first.key)
    assert p.cell(first.key) is first and p.cell(tuple(first.key)) is first
    trial = SimpleNamespace(
        task=first.key.task, condition=first.key.condition, level=first.key.level, policy="x"
    )
    assert p.cell(CellKey.of(trial)) is first
    assert [c.key for c in p.cells()] == list(dict.fromkeys(c.key for c in p.cells()))
    with pytest.raises(KeyError, match="no cell nope"):
        p.cell(CellKey("nope", None, None))


def test_the_index_is_no_part_of_equality_or_json():
    path = ROOT / "protocols" / "robustness.yaml"
    a, b = load_protocol(path).protocol, load_protocol(path).protocol
    a.cells()
    assert a == b and a.model_dump_json() == b.model_dump_json()
