"""The stopping-rule registry (`protocol.stopping_rules`): the schema takes its names and asks
its traits (looks, ring-scored cells, whether a rule stops at all), and an unknown rule is one
located line with a did-you-mean."""

from __future__ import annotations

import pytest

from evo0_eval.errors import ProtocolErrors
from evo0_eval.protocol import load_protocol
from evo0_eval.protocol import stopping_rules as sr
from evo0_eval.protocol.analysis_plan import Stopping
from tests.conftest import SMALL, write

PICK_ONLY = SMALL.split("conditions:")[0].replace(
    "    score: {kind: rings, max: 5, labels: {5: bullseye, 0: no grasp}}\n", ""
)


def _errors(tmp_path, text: str) -> list[str]:
    with pytest.raises(ProtocolErrors) as info:
        load_protocol(write(tmp_path / "p.yaml", text))
    return info.value.lines


def test_an_unknown_rule_is_one_located_line_with_a_hint(tmp_path):
    (line,) = _errors(tmp_path, PICK_ONLY + "stopping: {rule: anytme, n_max: 2}\n")
    assert "stopping" in line and "rule" in line
    assert "unknown stopping rule 'anytme' (did you mean 'anytime'?)" in line
    assert ", ".join(sr.rule_names()) in line


def test_the_schema_offers_exactly_the_registered_rules():
    enum = Stopping.model_json_schema()["properties"]["rule"]["enum"]
    rules = ["anytime", "group-sequential", "curtail", "betting", "none"]
    assert enum == list(sr.rule_names()) == rules
    for name in sr.rule_names():
        assert Stopping(rule=name).active is sr.stopping_rule(name).active
    assert not Stopping().active


@pytest.mark.parametrize("name", ["anytime", "group-sequential", "betting", "none"])
def test_looks_follow_the_rules_trait(name):
    if sr.stopping_rule(name).takes_looks:
        assert Stopping(rule=name, looks=[0.5, 1.0]).look_fractions() == (0.5, 1.0)
    else:
        with pytest.raises(ValueError, match="looks are for rule: group-sequential only"):
            Stopping(rule=name, looks=[0.5, 1.0])


@pytest.mark.parametrize("name", ["anytime", "group-sequential", "betting"])
def test_ring_scored_cells_follow_the_rules_trait(tmp_path, name):
    text = SMALL.split("conditions:")[0] + f"stopping: {{rule: {name}, n_max: 2}}\n"
    if sr.stopping_rule(name).stops_rings:
        assert load_protocol(write(tmp_path / "p.yaml", text)).protocol.stopping.rule == name
    else:
        (line,) = _errors(tmp_path, text)
        assert "task 'ring' is ring-scored: group-sequential stopping cannot stop it" in line
        assert "use rule: anytime or rule: betting or rule: none" in line


def test_a_taken_rule_name_is_refused():
    with pytest.raises(ValueError, match="already registered"):
        sr.register(sr.StoppingRule("anytime", "again"))
