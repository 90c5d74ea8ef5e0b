"""The protocol's `identity:` block: validated with one located line, in the JSON Schema,
and left out of the canonical JSON when absent (existing campaigns keep their sha256)."""

from __future__ import annotations

import json

import pytest

from evo0_eval.errors import ProtocolErrors
from evo0_eval.protocol import load_protocol
from evo0_eval.protocol.identity import allows_change
from evo0_eval.protocol.loader import canonical_json
from tests.conftest import cli, write

BASE = """\
name: idt
version: 1
policies: {baseline: pi0, compare: [evo0]}
tasks:
  - {id: pick, title: Pick, instruction: pick, trials: 1}
"""


@pytest.mark.parametrize(
    ("value", "expected"),
    [
        ("[pio]", "p.yaml:6:26: identity.allow_change names unknown policy 'pio' (did you mean"),
        ("[]", "p.yaml:6:26: identity.allow_change: allow_change lists no policy"),
        ("[pi0, pi0]", "policy 'pi0' is listed twice in allow_change"),
        ("1", "p.yaml:6:26: identity.allow_change: must be true, false or a list of policy"),
    ],
)
def test_a_bad_identity_block_is_one_located_line(tmp_path, value, expected):
    path = write(tmp_path / "p.yaml", BASE + f"identity: {{allow_change: {value}}}\n")
    with pytest.raises(ProtocolErrors) as err:
        load_protocol(path)
    assert len(err.value.lines) == 1 and expected in err.value.lines[0]


def test_unknown_key_gets_a_suggestion(tmp_path):
    path = write(tmp_path / "p.yaml", BASE + "identity: {allow_chnge: true}\n")
    res = cli("validate", str(path))
    assert res.returncode == 1 and "did you mean 'allow_change'" in res.stderr


def test_which_policies_may_change(tmp_path):
    every = load_protocol(write(tmp_path / "a.yaml", BASE + "identity: {allow_change: true}\n"))
    some = load_protocol(write(tmp_path / "b.yaml", BASE + "identity: {allow_change: [evo0]}\n"))
    none = load_protocol(write(tmp_path / "c.yaml", BASE))
    assert [allows_change(every.protocol.identity, p) for p in ("pi0", "evo0")] == [True, True]
    assert [allows_change(some.protocol.identity, p) for p in ("pi0", "evo0")] == [False, True]
    assert [allows_change(none.protocol.identity, p) for p in ("pi0", "evo0")] == [False, False]
    assert "identity" not in json.loads(canonical_json(none.protocol))
    assert json.loads(canonical_json(some.protocol))["identity"] == {"allow_change": ["evo0"]}


def test_the_json_schema_documents_it():
    doc = json.loads(cli("schema").stdout)
    assert "identity" in doc["properties"]
    assert "allow_change" in doc["$defs"]["Identity"]["properties"]
