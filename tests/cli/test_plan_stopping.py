"""`plan --power` on a protocol with a `stopping:` rule: the expected pairs a cell takes
under a stated effect, one line per stopping cell and `expected_pairs` in the JSON."""

from __future__ import annotations

import json
import re

import pytest

from tests.conftest import cli, write

PROTO = """\
name: seq
version: 1
seed: 5
policies: {baseline: pi0, compare: [evo0]}
stopping: {rule: anytime, n_max: 20}
tasks:
  - {id: pick, title: Pick, instruction: pick it, trials: 20}
  - {id: gs, title: GS, instruction: g, trials: 20,
     stopping: {rule: group-sequential, looks: [0.5, 1.0]}}
  - {id: other, title: Other, instruction: o, trials: 10, stopping: {rule: none}}
"""


def test_power_shows_the_pairs_a_stopping_rule_saves(tmp_path):
    path = write(tmp_path / "seq.yaml", PROTO)
    r = cli("plan", str(path), "--power")
    assert r.returncode == 0, r.stderr
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("stopping (")]
    assert len(lines) == 2  # `other` has no rule
    assert lines[0].startswith("stopping (anytime) pick: under +0.30 (30% -> 60%) expect ")
    assert lines[1].startswith("stopping (group-sequential) gs: ")
    for ln in lines:
        mean, n_max, saved = re.search(
            r"expect ([\d.]+) of (\d+) pairs, saving ([\d.]+)", ln
        ).groups()
        assert n_max == "20" and 0 < float(mean) <= 20
        assert abs(float(mean) + float(saved) - 20) < 0.11
    # the anytime rule stops early; O'Brien-Fleming's exact paired boundary at 10 pairs and
    # alpha 0.025 (spent 0.0015 < 2/1024) cannot be crossed, so it takes (nearly) all 20
    assert float(re.search(r"expect ([\d.]+)", lines[0]).group(1)) < 19


@pytest.mark.slow
def test_power_json_carries_expected_pairs_and_a_bigger_effect_saves_more(tmp_path):
    path = write(tmp_path / "seq.yaml", PROTO)

    def rows(effect: str) -> dict:
        r = cli("plan", str(path), "--power", "--format", "json", "--effect", effect)
        assert r.returncode == 0, r.stderr
        return {row["where"]: row for row in json.loads(r.stdout) if row["scope"] == "cell"}

    small, big = rows("0.2"), rows("0.6")
    assert small["other"]["expected_pairs"] is None
    e = big["pick"]["expected_pairs"]
    assert e["rule"] == "anytime" and e["n_max"] == 20 and e["p2"] == 0.9
    assert e["alpha"] == 0.025  # Bonferroni over the two stopping cells, as the run uses
    # both save pairs (a small effect mostly by futility, a big one by deciding)
    assert e["pairs_saved"] > 3 and small["pick"]["expected_pairs"]["pairs_saved"] > 3
    assert e["power"] > small["pick"]["expected_pairs"]["power"]
    assert big["gs"]["expected_pairs"]["rule"] == "group-sequential"
