"""Issue 12 §4-§5: deviations from the plan, and each audit defect reproduced then fixed,
through the real store (repo writes, import) and the report's JSON."""

from __future__ import annotations

import json
from datetime import timedelta

import numpy as np
import pytest

from evo0_eval.protocol.loader import load_protocol
from evo0_eval.report.collect import collect_report
from evo0_eval.scoring import Outcome
from evo0_eval.store.reads.queries import ReportQueries
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import invalidation, lifecycle, lookups, outcome_versions
from evo0_eval.store.writes.bulk import insert_campaign
from evo0_eval.transfer.importer import validate_file
from tests.conftest import PROTOCOLS, write
from tests.report.conftest import invoke

ONE = """\
name: one
version: "1"
policies: {baseline: pi0, compare: [evo0]}
tasks:
  - {id: t, title: T, instruction: do t, trials: 8}
"""
RINGS = """\
name: ring
version: "1"
policies: {baseline: pi0, compare: [evo0]}
tasks:
  - {id: r, title: R, instruction: do r, trials: 6, score: {kind: rings, max: 5}}
"""


def _report(db: str, ids=None, seed=0):
    store = open_store(db, create=False)
    with store.session() as s:
        q = ReportQueries(s)
        out = collect_report(q, q.campaigns(ids), baseline=None, rng=np.random.default_rng(seed))
    store.close()
    return out


def _import(db: str, protocol, rows: list[str], tmp_path, name="f") -> int:
    f = write(tmp_path / f"{name}.csv", "\n".join(rows) + "\n")
    loaded = load_protocol(protocol)
    store = open_store(db)
    with store.session() as s:
        cid = insert_campaign(s, loaded, validate_file(f, loaded.protocol), source=str(f)).id
    store.close()
    return cid


def test_deviations_list_invalid_amend_undo_unblind_skipped(tmp_path):
    proto = write(tmp_path / "one.yaml", ONE)
    db = str(tmp_path / "d.db")
    store = open_store(db)
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(proto))
        trials = lookups.pending_trials(s, camp.id)
        invalidation.invalidate(s, trials[0], "gripper cable", "alice")
        for t in lookups.pending_trials(s, camp.id)[:-2]:
            outcome_versions.record_outcome(
                s, t, Outcome(success=t.initial_index % 2 == 0), "alice"
            )
        done = [t for t in lookups.pending_trials(s, camp.id)]
        scored = s.query(m.Trial).filter_by(campaign_id=camp.id, status=m.DONE).all()
        outcome_versions.amend(s, scored[0], Outcome(success=True), "misread the sticker", "alice")
        outcome_versions.undo_last(s, camp.id, "alice")
        first = min(o.recorded_at for o in s.query(m.Outcome).all())
        s.add(
            m.Event(
                campaign_id=camp.id,
                trial_id=None,
                kind="unblind",
                operator="bob",
                at=first - timedelta(seconds=1),
                payload={"reason": "curious"},
            )
        )
        done[-1].status = "skipped"  # as sequential stopping marks it
        s.commit()
        cid = camp.id
    store.close()
    r = _report(db, [cid])
    kinds = [d.kind for d in r.deviations]
    for kind in ("invalid", "amend", "undo", "unblind", "skipped", "incomplete"):
        assert kind in kinds, kinds
    inv = next(d for d in r.deviations if d.kind == "invalid")
    assert "gripper cable" in inv.text and "replaced" in inv.text
    assert "misread the sticker" in next(d.text for d in r.deviations if d.kind == "amend")
    assert "before the campaign's last trial" in next(
        d.text for d in r.deviations if d.kind == "unblind"
    )
    assert all(c.n + c.pending + c.invalid <= 9 for c in r.cells)  # skipped is not counted
    d = json.loads(__import__("evo0_eval.report.render.data", fromlist=["x"]).render_json(r))
    assert {x["kind"] for x in d["deviations"]} >= {"invalid", "unblind", "skipped"}


@pytest.mark.slow
def test_clean_campaign_says_none(tmp_path):
    proto = write(tmp_path / "one.yaml", ONE)
    db = str(tmp_path / "c.db")
    rows = ["task,policy,initial,success"] + [
        f"t,{p},{i + 1},{'y' if i < 4 else 'n'}" for p in ("pi0", "evo0") for i in range(8)
    ]
    _import(db, proto, rows, tmp_path)
    res = invoke("report", "--db", db, "--format", "md", "--out", "-")
    assert "### Deviations from the plan" in res.stdout
    assert "| None | None: every planned trial" in res.stdout


def test_partial_import_is_incomplete(tmp_path):
    """Defect 6: 3 of 8 planned trials imported must read as incomplete."""
    proto = write(tmp_path / "one.yaml", ONE)
    db = str(tmp_path / "p.db")
    rows = ["task,policy,initial,success"] + [
        f"t,{p},{i + 1},y" for p in ("pi0", "evo0") for i in range(3)
    ]
    _import(db, proto, rows, tmp_path)
    r = _report(db)
    inc = [d for d in r.deviations if d.kind == "incomplete"]
    assert len(inc) == 2 and "3 of 8 planned trials imported" in inc[0].text
    status = json.loads(invoke("status", "--db", db, "--format", "json").stdout)
    assert status["planned"] == 16 and status["done"] == 6 and status["incomplete_cells"] == 1
    shown = invoke("status", "--db", db)
    assert "incomplete: 1 cell(s)" in shown.stdout


def _paired_rows(order):
    rows = ["task,policy,initial,success"]
    for p in ("pi0", "evo0"):
        for i in order:
            win = i < (3 if p == "pi0" else 7)
            rows.append(f"t,{p},{i + 1},{'y' if win else 'n'}")
    return rows


def test_import_without_initial_gets_no_invented_pairs(tmp_path):
    """Defect 1: without an `initial` column the importer fills initial conditions by row
    order, and the report used to run McNemar over those invented pairs."""
    proto = write(tmp_path / "one.yaml", ONE)
    db = str(tmp_path / "i.db")
    with_initial = _import(db, proto, _paired_rows(range(8)), tmp_path, "a")
    rows = [
        ",".join(x for j, x in enumerate(r.split(",")) if j != 2) for r in _paired_rows(range(8))
    ]
    without = _import(db, proto, rows, tmp_path, "b")
    r = _report(db, [with_initial, without])
    by = {c.table: c for c in r.comparisons}
    names = [t.name for t in r.tables]
    assert by[names[0]].paired_p is not None
    assert by[names[1]].paired_p is None
    assert any("no paired test" in n and "name no initial conditions" in n for n in r.notes)


def test_ring_constant_sample_has_no_zero_width_interval(tmp_path):
    """Defect 5b: a constant ring sample printed a zero-width "95% CI"."""
    proto = write(tmp_path / "ring.yaml", RINGS)
    db = str(tmp_path / "r.db")
    rows = (
        ["task,policy,initial,score"]
        + [f"r,pi0,{i + 1},3" for i in range(6)]
        + [f"r,evo0,{i + 1},{i % 5}" for i in range(6)]
    )
    _import(db, proto, rows, tmp_path)
    r = _report(db)
    pi0 = next(c for c in r.cells if c.policy == "pi0")
    assert pi0.ci_low is None and pi0.ci_high is None and "all trials scored 3" in pi0.note


def test_bootstrap_interval_does_not_depend_on_other_campaigns(tmp_path):
    """Defect 5a: one shared generator made a cell's interval change when another campaign
    joined the report; now each cell has its own stream, recorded in provenance."""
    proto = write(tmp_path / "ring.yaml", RINGS)
    db = str(tmp_path / "b.db")
    rows = ["task,policy,initial,score"] + [
        f"r,{p},{i + 1},{(i * 7 + len(p)) % 6}" for p in ("pi0", "evo0") for i in range(6)
    ]
    a = _import(db, proto, rows, tmp_path, "a")
    b = _import(db, proto, rows, tmp_path, "b")
    alone = next(c for c in _report(db, [b]).cells if c.policy == "evo0")
    both = _report(db, [a, b])
    joined = next(c for c in both.cells if c.policy == "evo0" and c.table.endswith(f"#{b}"))
    assert (alone.ci_low, alone.ci_high) == (joined.ci_low, joined.ci_high)
    prov = both.provenance["statistics"]
    assert prov["bootstrap_seed"] == 0 and prov["bootstrap_resamples"] == 2000
    assert prov["scipy"] and prov["statsmodels"] and prov["numpy"]


def test_correlated_strata_are_not_pooled_and_shared_initials_warn():
    """Defect 2: strata replaying the same draws were pooled as independent (one failure
    counted once per stratum). With common random numbers the pooled test is refused; strata
    of one task sharing initial conditions carry a warning."""
    from evo0_eval.protocol.schema import Protocol
    from evo0_eval.report.collect import _correlated
    from evo0_eval.report.tables.build import Part, build_report
    from evo0_eval.report.tables.spec import table_info
    from evo0_eval.store.reads.counts import CampaignRecord, CellCounts

    doc = {
        "name": "rob",
        "version": "1",
        "policies": {"baseline": "pi0", "compare": ["evo0"]},
        "analysis": {"common_random_numbers": True},
        "tasks": [{"id": "can", "title": "C", "instruction": "c", "trials": 10}],
        "conditions": [{"id": f"c{i}", "title": f"C{i}"} for i in range(11)],
    }
    p = Protocol.model_validate(doc)
    camp = CampaignRecord(1, p, "rob", "1", "x", None, "t", "sim", 0, None, None)
    why = _correlated(camp)
    assert "share random draws" in why
    counts = {
        ("can", f"c{i}", f"c{i}", pol): CellCounts(
            1, "can", f"c{i}", f"c{i}", pol, n=10, successes=9 if pol == "pi0" else 10
        )
        for i in range(11)
        for pol in ("pi0", "evo0")
    }
    info = table_info(p, "rob", 1)
    independent = build_report([Part(info, counts)], rng=np.random.default_rng(0))
    assert independent.pooled[0].p_value is not None
    assert "share initial conditions" in independent.pooled[0].warning
    crn = build_report([Part(info, counts, correlated=why)], rng=np.random.default_rng(0))
    assert crn.pooled[0].p_value is None and "share random draws" in crn.pooled[0].test
    assert crn.summary[0].verdict == "insufficient"


def test_sim_seeds_are_independent_across_cells_unless_crn():
    from evo0_eval.backends.sim import seeding
    from evo0_eval.protocol.schema import Protocol

    base = {
        "name": "s",
        "version": "1",
        "policies": {"baseline": "a", "compare": ["b"]},
        "tasks": [{"id": "t", "title": "T", "instruction": "t", "trials": 2}],
        "conditions": [{"id": "x", "title": "X"}, {"id": "y", "title": "Y"}],
    }
    indep = Protocol.model_validate(base)
    crn = Protocol.model_validate({**base, "analysis": {"common_random_numbers": True}})
    sx, sy = seeding.stratum(indep, "x", "x"), seeding.stratum(indep, "y", "y")
    assert seeding.episode_seed(1, "t", 0, sx) != seeding.episode_seed(1, "t", 0, sy)
    assert seeding.stratum(crn, "x", "x") is None
    assert seeding.stratum(indep, None, None) is None  # task cells: unchanged identity
    assert seeding.episode_seed(1, "t", 0, None) == seeding.episode_seed(1, "t", 0)


@pytest.mark.slow
def test_reproduction_check_reports_difference_tost_and_assumed_n(paper_db):
    """Defect 4: a non-significant consistency p was read as reproduction."""
    res = invoke(
        "report", "--db", paper_db, "--reference", "evo0-paper", "--format", "json", "--out", "-"
    )
    assert res.returncode == 0, res.stderr
    cells = [c for c in json.loads(res.stdout)["cells"] if c.get("ref_verdict")]
    peg = next(c for c in cells if c["task"] == "peg_in_hole" and c["policy"] == "evo0")
    assert peg["ref_diff"] == pytest.approx(0.0) and peg["ref_margin"] == 0.15
    assert peg["ref_diff_ci_low"] < 0 < peg["ref_diff_ci_high"]
    assert peg["ref_verdict"] == "not shown equivalent"  # 15 trials cannot show +-15 points
    assert peg["ref_tost_p_adjusted"] >= peg["ref_tost_p"]
    wide = invoke(
        "report",
        "--db",
        paper_db,
        "--reference",
        "evo0-paper",
        "--format",
        "json",
        "--out",
        "-",
        "--margin",
        "0.6",
    )
    peg2 = next(
        c
        for c in json.loads(wide.stdout)["cells"]
        if c["task"] == "peg_in_hole" and c["policy"] == "evo0"
    )
    # issue 22: the margin is the protocol's; the flag only adds a labelled exploratory note
    assert peg2["ref_verdict"] == "not shown equivalent" and peg2["ref_margin"] == 0.15
    assert any(n.startswith("exploratory") for n in json.loads(wide.stdout)["notes"])
    bad = invoke("report", "--db", paper_db, "--margin", "2")
    assert bad.returncode == 1 and "--margin" in bad.stderr
    shown = invoke("reference", "show", "evo0-paper")
    assert "robustness: trial counts are not published; assumed n = 10" in shown.stdout


def test_plan_power_states_what_15_trials_detect():
    res = invoke(
        "plan", str(PROTOCOLS / "realworld.yaml"), "--power", "--effect", "0.4", "--format", "json"
    )
    assert res.returncode == 0, res.stderr
    rows = json.loads(res.stdout)
    peg = next(r for r in rows if r["where"] == "peg_in_hole")
    assert peg["n"] == 15 and 0.78 < peg["p2_up"] < 0.82  # 30% -> ~80%: +50 points
    assert peg["power_at_effect"] == pytest.approx(0.59, abs=0.01)  # 30% -> 70%
    assert any(r["scope"] == "primary" for r in rows)
    bad = invoke("plan", str(PROTOCOLS / "realworld.yaml"), "--power", "--baseline-rate", "1.5")
    assert bad.returncode == 1 and "baseline-rate" in bad.stderr


THREE = """\
name: three
version: "1"
policies: {baseline: pi0, compare: [evo0, evo1]}
analysis: {comparisons: all-pairs}
tasks:
  - {id: t, title: T, instruction: do t, trials: 12}
"""


@pytest.mark.slow
def test_three_policies_get_cochran_q_and_holm_mcnemar(tmp_path):
    from statsmodels.stats.contingency_tables import cochrans_q

    proto = write(tmp_path / "three.yaml", THREE)
    db = str(tmp_path / "q.db")
    wins = {"pi0": 3, "evo0": 9, "evo1": 6}
    rows = ["task,policy,initial,success"] + [
        f"t,{p},{i + 1},{'y' if i < k else 'n'}" for p, k in wins.items() for i in range(12)
    ]
    _import(db, proto, rows, tmp_path)
    r = _report(db)
    (omni,) = r.omnibus
    x = np.array([[i < k for k in wins.values()] for i in range(12)], dtype=float)
    assert omni["blocks"] == 12
    assert omni["p_value"] == pytest.approx(float(cochrans_q(x).pvalue))
    paired = [c for c in r.comparisons if c.paired_p is not None]
    assert {(c.policy, c.baseline) for c in paired} == {
        ("evo0", "pi0"),
        ("evo1", "pi0"),
        ("evo1", "evo0"),
    }
    from evo0_eval import stats

    assert [c.paired_p_adjusted for c in paired] == pytest.approx(
        stats.holm([c.paired_p for c in paired])
    )
