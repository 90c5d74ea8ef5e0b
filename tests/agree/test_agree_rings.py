"""`agree` between two campaigns with a ring-scored task (issue: joints, item 5): a ring trial
stores no success, and counting it as a failure would rank every policy 0 % on both sides and
report a perfect agreement that is not there."""

from __future__ import annotations

import json
from pathlib import Path

from evo0_eval.scoring import Outcome
from tests.conftest import write
from tests.report.conftest import invoke, record_all

PROTOCOL = """\
name: mix
version: 1
seed: 1
policies: {baseline: a, compare: [b, c]}
tasks:
  - {id: ring, title: Ring, instruction: center it, trials: 6, score: {kind: rings, max: 5}}
  - {id: pick, title: Pick, instruction: pick it, trials: 6}
"""
RATES = {"a": 1, "b": 3, "c": 5}  # successes of 6 on the binary task, per policy


def test_ring_tasks_are_left_out_with_a_note_never_counted_as_failures(tmp_path: Path):
    db = f"sqlite:///{tmp_path / 'a.db'}"
    proto = write(tmp_path / "mix.yaml", PROTOCOL)

    def outcome(trial):
        if trial.task == "ring":
            return Outcome(score=(trial.initial_index + RATES[trial.policy]) % 6)
        return Outcome(success=trial.initial_index < RATES[trial.policy])

    record_all(db, proto, outcome)
    record_all(db, proto, outcome)
    res = invoke("agree", "--db", db, "--sim", "1", "--real", "2", "--format", "json")
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert {c["task"] for c in out["cells"]} == {"pick"}
    assert [t["task"] for t in out["tasks"]] == ["pick"]
    assert any("ring" in n and "left out" in n and n.startswith("sim:") for n in out["notes"])
    assert any("ring" in n and "left out" in n and n.startswith("real:") for n in out["notes"])
    assert out["pooled"]["policies"] == {p: {"sim": k / 6, "real": k / 6} for p, k in RATES.items()}
