"""`evo0-eval regress`: a deliberately degraded campaign fails (exit 1, the dropped cell
named), an equal one passes; p-values are the one-sided exact test, Holm-adjusted."""

from __future__ import annotations

import pytest

from evo0_eval import stats
from evo0_eval.protocol.loader import load_protocol
from evo0_eval.regress.check import regress
from evo0_eval.store.reads.queries import ReportQueries
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes.bulk import insert_campaign
from evo0_eval.transfer.importer import validate_file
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
                    lines.append(
                        f"{task},{policy},{i + 1},{'y' if i < counts[(task, policy)] else 'n'},"
                    )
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
    # ring cells are tested too now (one-sided Brunner-Munzel): 3 cells x 2 policies
    assert "No significant drop in 6 tested cell(s)" in res.stdout
    assert "brunner-munzel one-sided" in res.stdout


@pytest.mark.slow
def test_degraded_campaign_fails(ci_db):
    res = cli("regress", "--db", ci_db, "--baseline", "1", "--candidate", "3")
    assert res.returncode == 1, res.stdout + res.stderr
    assert "DROPPED" in res.stdout and "1 of 6 tested cell(s) dropped" in res.stdout
    store = open_store(ci_db)
    with store.session() as s:
        result = regress(ReportQueries(s), 1, 3)
    assert [(r.task, r.policy) for r in result.dropped] == [("a", "evo0")]
    rows = [r for r in result.rows if r.metric != "score"]
    raw = [stats.one_sided_drop(GOOD[(r.task, r.policy)], 30, r.k_cand, 30) for r in rows]
    ring = [r for r in result.rows if r.metric == "score"]
    assert len(ring) == 2 and all(r.p_value is not None for r in ring)
    result.rows = rows  # the Holm check below is over the binary rows' raw p-values
    assert [r.p_value for r in result.rows] == pytest.approx([p for p, _ in raw])
    everything = stats.holm([p for p, _ in raw] + [r.p_value for r in ring])
    assert [r.p_adjusted for r in rows] == pytest.approx(everything[: len(rows)])
    assert result.rows[0].test == raw[0][1]


def test_improvement_is_not_a_drop(ci_db):
    """One-sided: the baseline campaign 'dropping' relative to the candidate is fine."""
    res = invoke("regress", "--db", ci_db, "--baseline", "3", "--candidate", "1")
    assert res.returncode == 0, res.stdout + res.stderr


def test_usage_errors_exit_2(ci_db):
    """Exit codes: 1 = a significant drop, 2 = the question could not be asked, 0 = no drop."""
    res = invoke("regress", "--db", ci_db, "--baseline", "1", "--candidate", "9")
    assert res.returncode == 2 and "no campaign 9; campaigns here: 1, 2, 3" in res.stderr
    res = invoke("regress", "--db", ci_db, "--baseline", "1", "--candidate", "1")
    assert res.returncode == 2 and "same campaign" in res.stderr
    res = invoke("regress", "--db", ci_db, "--baseline", "1", "--candidate", "2", "--alpha", "2")
    assert res.returncode == 2 and "--alpha" in res.stderr


OTHER = """name: other
version: "1"
policies: {baseline: pi0, compare: [evo0]}
tasks:
  - {id: z, title: Z, instruction: do z, trials: 3}
"""


def test_no_cells_in_common_is_a_usage_error(ci_db, tmp_path):
    write(tmp_path / "other.yaml", OTHER)
    f = write(tmp_path / "o.csv", "task,policy,initial,success\nz,pi0,1,y\nz,evo0,1,n\n")
    loaded = load_protocol(tmp_path / "other.yaml")
    store = open_store(ci_db)
    with store.session() as s:
        insert_campaign(s, loaded, validate_file(f, loaded.protocol), source=str(f))
    store.close()
    res = invoke("regress", "--db", ci_db, "--baseline", "1", "--candidate", "4")
    assert res.returncode == 2 and "no cells in common" in res.stderr


def test_untested_cells_are_listed_not_ok_and_strict_fails(ci_db, tmp_path):
    """Defect: a cell with n < 5 used to count as "ok". Now it is listed as untested, the
    summary counts only tested cells, and --strict makes it exit 1."""
    lines = ["task,policy,initial,success,score"]
    for task, n in (("a", 3), ("b", 30)):
        for policy in ("pi0", "evo0"):
            lines += [
                f"{task},{policy},{i + 1},{'y' if i < GOOD[(task, policy)] else 'n'},"
                for i in range(n)
            ]
    lines += [f"r,{p},{i + 1},,{i % 6}" for p in ("pi0", "evo0") for i in range(30)]
    f = write(tmp_path / "partial.csv", "\n".join(lines) + "\n")
    loaded = load_protocol(tmp_path / "ci.yaml")
    store = open_store(ci_db)
    with store.session() as s:
        insert_campaign(s, loaded, validate_file(f, loaded.protocol), source=str(f))
    store.close()
    res = invoke("regress", "--db", ci_db, "--baseline", "1", "--candidate", "4")
    assert res.returncode == 0, res.stdout + res.stderr
    assert "UNTESTED: a pi0" in res.stdout and "UNTESTED: a evo0" in res.stdout
    assert "No significant drop in 4 tested cell(s)" in res.stdout
    strict = invoke("regress", "--db", ci_db, "--baseline", "1", "--candidate", "4", "--strict")
    assert strict.returncode == 1 and "--strict: failing" in strict.stdout


def test_ring_drop_is_detected_one_sided():
    rng = __import__("numpy").random.default_rng(0)
    base = [5, 4, 4, 5, 3, 4, 5, 4, 3, 5]
    worse = [1, 2, 0, 1, 2, 1, 0, 2, 1, 3]
    p, test = stats.one_sided_ring_drop(base, worse, rng=rng)
    assert p < 0.001 and "one-sided" in test
    p_up, _ = stats.one_sided_ring_drop(worse, base, rng=rng)  # an improvement is no drop
    assert p_up > 0.99
    p_const, test_const = stats.one_sided_ring_drop([5] * 6, [0] * 6, rng=rng)
    assert p_const < 0.01 and "permutation" in test_const
