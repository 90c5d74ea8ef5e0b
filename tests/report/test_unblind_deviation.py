"""An unblinding before the campaign's end is a deviation at once (issue: joints, item 9),
not only once another trial has been scored after it."""

from __future__ import annotations

import json

from evo0_eval.scoring import Outcome
from tests.conftest import write
from tests.report.conftest import invoke, record_all

PROTOCOL = """\
name: early
version: 1
seed: 2
policies: {baseline: a, compare: [b]}
tasks:
  - {id: pick, title: Pick, instruction: pick it, trials: 4}
"""


def _unblind_deviations(tmp_path, outcome) -> list[dict]:
    db = f"sqlite:///{tmp_path / 'u.db'}"
    record_all(db, write(tmp_path / "p.yaml", PROTOCOL), outcome)  # unblinds at the end
    res = invoke("report", "--db", db, "--format", "json", "--out", str(tmp_path / "out"))
    assert res.returncode == 0, res.stderr
    data = json.loads(next((tmp_path / "out").glob("*.json")).read_text())
    return [d for d in data["deviations"] if d["kind"] == "unblind"]


def test_unblinding_with_pending_trials_is_a_deviation_before_any_later_score(tmp_path):
    devs = _unblind_deviations(
        tmp_path, lambda t: Outcome(success=True) if t.initial_index < 2 else None
    )
    assert len(devs) == 1
    assert "4 trial(s) still pending" in devs[0]["text"]


def test_unblinding_after_the_last_trial_is_no_deviation(tmp_path):
    assert _unblind_deviations(tmp_path, lambda t: Outcome(success=True)) == []
