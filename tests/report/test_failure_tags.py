"""The failure-tag breakdown (issue 10): per table and policy, how many failed trials carry
each tag, from one GROUP BY on the tags list (run on SQLite and PostgreSQL)."""

from __future__ import annotations

import json

from evo0_eval.scoring import Outcome
from tests.conftest import write
from tests.report.conftest import invoke, record_all

TAGGED = """
name: tagged
version: "1"
policies: {baseline: pi0, compare: [evo0]}
failure_tags: [not_grasped, dropped, timeout]
tasks:
  - id: t1
    title: pick
    instruction: pick it
    trials: 6
"""
# per policy, initial condition -> (success, tags); a tag on a success is not a failure tag
PLAN = {
    "pi0": {
        0: (True, ()),
        1: (True, ()),
        2: (False, ("not_grasped",)),
        3: (False, ("not_grasped",)),
        4: (False, ("dropped", "not_grasped")),
        5: (False, ("timeout",)),
    },
    "evo0": {
        0: (True, ("dropped",)),
        1: (True, ()),
        2: (True, ()),
        3: (True, ()),
        4: (False, ()),
        5: (False, ("dropped",)),
    },
}


def _outcome(trial) -> Outcome:
    success, tags = PLAN[trial.policy][trial.initial_index]
    return Outcome(success=success, tags=tags)


def test_failure_tags_in_json_and_markdown(tmp_path, db_url):
    record_all(db_url, write(tmp_path / "tagged.yaml", TAGGED), _outcome)
    res = invoke("report", "--db", db_url, "--format", "json", "--out", "-")
    assert res.returncode == 0, res.stderr
    rows = {
        (r["policy"], r["tag"]): (r["count"], r["failed"], r["n"])
        for r in json.loads(res.stdout)["tags"]
    }
    assert rows == {
        ("pi0", "not_grasped"): (3, 4, 6),
        ("pi0", "dropped"): (1, 4, 6),
        ("pi0", "timeout"): (1, 4, 6),
        ("evo0", "dropped"): (1, 2, 6),
    }
    assert all(r["table"] == "tagged" for r in json.loads(res.stdout)["tags"])
    res = invoke("report", "--db", db_url, "--format", "md", "--out", "-")
    assert res.returncode == 0, res.stderr
    md = res.stdout
    assert "### Failure tags" in md
    line = next(x for x in md.splitlines() if "not_grasped" in x or "not\\_grasped" in x)
    assert "3/4" in line and "75.0%" in line
    evo = next(x for x in md.splitlines() if "dropped" in x and "1/2" in x)
    assert "50.0%" in evo


def test_no_tagged_failures_no_breakdown(tmp_path, db_url):
    record_all(
        db_url,
        write(tmp_path / "tagged.yaml", TAGGED),
        lambda t: Outcome(success=t.initial_index < 3),
    )
    res = invoke("report", "--db", db_url, "--format", "json", "--out", "-")
    assert json.loads(res.stdout)["tags"] == []
    res = invoke("report", "--db", db_url, "--format", "md", "--out", "-")
    assert "Failure tags" not in res.stdout
