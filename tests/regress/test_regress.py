"""`evo0-eval regress`: a deliberately degraded campaign fails (exit 1, the dropped cell
named), an equal one passes; p-values are the one-sided exact test, Holm-adjusted."""

from __future__ import annotations

import pytest

from evo0_eval.protocol.loader import load_protocol
from evo0_eval.report import stats
from evo0_eval.store.bulk import insert_campaign
from evo0_eval.transfer.importer import validate_file
from evo0_eval.regress.check import regress
from evo0_eval.store.db import open_store
from evo0_eval.store.queries import ReportQueries
from tests.conftest import cli, write
from tests.report.conftest import invoke

PROTOCOL = """\
name: ci
version: "1"
policies: {baseline: pi0, compare: [evo0]}
tasks:
  - {id: a, title: A, instruction: do a, trials: 30}
  - {id: b, title: B, instruction: do b, trials: 30}
  - {id: r, title: R, instruction: do r, trials: 30, score: {kind: rings, max: 5}}
"""
GOOD = {("a", "pi0"): 15, ("a", "evo0"): 25, ("b", "pi0"): 12, ("b", "evo0"): 20}


def _campaign(tmp_path, db: str, name: str, counts: dict) -> None:
    lines = ["task,policy,initial,success,score"]
    for task in ("a", "b", "r"):
        for policy in ("pi0", "evo0"):
            for i in range(30):
                if task == "r":
                    lines.append(f"r,{policy},{i + 1},,{i % 6}")
                else:
                    lines.append(f"{task},{policy},{i + 1},{'y' if i < counts[(task, policy)] else 'n'},")
    f = write(tmp_path / f"{name}.csv", "\n".join(lines) + "\n")
    loaded = load_protocol(tmp_path / "ci.yaml")
    store = open_store(db)
    with store.session() as s:
        insert_campaign(s, loaded, validate_file(f, loaded.protocol), source=str(f))
    store.close()


@pytest.fixture
def ci_db(tmp_path, db_url):
    write(tmp_path / "ci.yaml", PROTOCOL)
    db = db_url
    _campaign(tmp_path, db, "good", GOOD)
    _campaign(tmp_path, db, "same", GOOD)
    _campaign(tmp_path, db, "worse", {**GOOD, ("a", "evo0"): 8})
    return db


def test_equal_campaign_passes(ci_db):
    res = invoke("regress", "--db", ci_db, "--baseline", "1", "--candidate", "2")
    assert res.returncode == 0, res.stdout + res.stderr
    assert "No significant drop in 4 tested cell(s)" in res.stdout
    assert "not tested: r: ring score" in res.stdout


def test_degraded_campaign_fails(ci_db):
    res = cli("regress", "--db", ci_db, "--baseline", "1", "--candidate", "3")
    assert res.returncode == 1, res.stdout + res.stderr
    assert "DROPPED" in res.stdout and "1 cell(s) dropped significantly" in res.stdout
    store = open_store(ci_db)
    with store.session() as s:
        result = regress(ReportQueries(s), 1, 3)
    assert [(r.task, r.policy) for r in result.dropped] == [("a", "evo0")]
    raw = [stats.one_sided_drop(GOOD[(r.task, r.policy)], 30, r.k_cand, 30) for r in result.rows]
    assert [r.p_value for r in result.rows] == pytest.approx([p for p, _ in raw])
    assert [r.p_adjusted for r in result.rows] == pytest.approx(stats.holm([p for p, _ in raw]))
    assert result.rows[0].test == raw[0][1]


def test_improvement_is_not_a_drop(ci_db):
    """One-sided: the baseline campaign 'dropping' relative to the candidate is fine."""
    res = invoke("regress", "--db", ci_db, "--baseline", "3", "--candidate", "1")
    assert res.returncode == 0, res.stdout + res.stderr


def test_bad_arguments(ci_db):
    res = invoke("regress", "--db", ci_db, "--baseline", "1", "--candidate", "9")
    assert res.returncode == 1 and "no campaign 9; campaigns here: 1, 2, 3" in res.stderr
    res = invoke("regress", "--db", ci_db, "--baseline", "1", "--candidate", "1")
    assert res.returncode == 1 and "same campaign" in res.stderr
    res = invoke("regress", "--db", ci_db, "--baseline", "1", "--candidate", "2", "--alpha", "2")
    assert res.returncode == 1 and "--alpha" in res.stderr
