"""The report's reads (`store.reads.queries`): counts equal a recount of the ORM rows, only current
outcomes count, invalid and pending trials are apart, the work is a fixed number of GROUP BY
queries on the caller's session (no second connection, no thread), and the answers are frozen."""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest
from sqlalchemy import event, select

from evo0_eval import stats
from evo0_eval.report.collect import collect_report
from evo0_eval.scoring import Outcome
from evo0_eval.store.reads.queries import ReportQueries
from evo0_eval.store.reads.report_counts import aggregate
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import outcome_versions
from tests.conftest import PROTOCOLS
from tests.report.conftest import PAPER, RINGS, paper_db, record_all  # noqa: F401


def _messy_outcome(t):
    """Robustness campaign with an invalidated trial, pending trials and staged scores."""
    if t.condition == "height" and t.level == "up_15mm":
        return None  # left pending
    if t.condition == "camera" and t.initial_index == 0 and t.replaces_id is None:
        return "invalid"
    if t.condition == "distractor":
        picked = t.initial_index < (6 if t.policy == "pi0" else 10)
        placed = picked and t.initial_index < (2 if t.policy == "pi0" else 7)
        return Outcome(
            success=placed, stages=(picked, placed), tags=("no_grasp",) if not picked else ()
        )
    return Outcome(success=(t.initial_index + (t.policy == "evo0")) % 3 == 0)


@pytest.fixture
def messy_db(make_db_url):
    db = make_db_url("messy")
    record_all(
        db,
        PROTOCOLS / "robustness.yaml",
        _messy_outcome,
        operator="bob",
        binding=lambda t: "scripted:noisy?depth_mm=20" if t.policy == "pi0" else None,
    )
    store = open_store(db)
    with store.session() as s:  # amend one trial: only the new version may count
        t = s.scalars(
            select(m.Trial)
            .where(m.Trial.condition == "base", m.Trial.policy == "pi0", m.Trial.status == m.DONE)
            .order_by(m.Trial.seq)
        ).first()
        outcome_versions.amend(
            s, t, Outcome(success=not t.outcome.success), "rescored from video", "carol"
        )
    store.close()
    return db


def _orm_recount(session, cid):
    """Reference counts the slow way: one ORM object per trial."""
    n, k, inv, pend, stages = Counter(), Counter(), Counter(), Counter(), Counter()
    for t in session.scalars(select(m.Trial).where(m.Trial.campaign_id == cid)):
        key = (t.task, t.condition, t.level, t.policy)
        if t.status == m.INVALID:
            inv[key] += 1
        elif t.status == m.PENDING:
            pend[key] += 1
        else:
            n[key] += 1
            k[key] += bool(t.outcome.success)
            for st in t.outcome.stages:
                stages[(*key, st.position)] += st.passed
    return n, k, inv, pend, stages


@pytest.mark.slow
def test_counts_equal_orm_recount(messy_db):
    store = open_store(messy_db)
    with store.session() as s:
        agg = aggregate(s, [1], stages=True, paired={1: ("pi0", ["evo0"])})
        n, k, inv, pend, stages = _orm_recount(s, 1)
    cells = agg.of_campaign(1)
    assert {key: c.n for key, c in cells.items() if c.n} == dict(n)
    assert {key: c.successes for key, c in cells.items() if c.successes} == {
        x: v for x, v in k.items() if v
    }
    assert {key: c.invalid for key, c in cells.items() if c.invalid} == dict(inv)
    assert {key: c.pending for key, c in cells.items() if c.pending} == dict(pend)
    got = {(*key, pos): p for key, c in cells.items() for pos, (_, p) in c.stage_passes.items()}
    assert {x: v for x, v in got.items() if v} == {x: v for x, v in stages.items() if v}
    assert sum(inv.values()) == 4 and sum(pend.values()) == 20
    span = agg.spans[1]
    assert span.operators == {"bob", "carol"} and span.invalid == 4 and span.pending == 20
    assert cells[("can_frontal", "base", "base", "pi0")].bindings == {"scripted:noisy?depth_mm=20"}


def _selects(db: str) -> list[str]:
    store = open_store(db)
    statements: list[str] = []
    event.listen(
        store.engine,
        "before_cursor_execute",
        lambda *a: statements.append(a[2]) if a[2].lstrip().upper().startswith("SELECT") else None,
    )
    with store.session() as s:
        aggregate(s, [1], stages=True, paired={1: ("pi0", ["evo0"])})
    return statements


@pytest.mark.slow
def test_aggregate_is_a_fixed_number_of_queries(paper_db, messy_db):
    """No per-trial work in Python: main + span + one pairing query per compared policy,
    also when cells mix operators (the messy campaign was amended); the main GROUP BY reads
    trials alone (their cached current outcome, tags and stages), never outcomes or stages;
    the span is min/max alone (index seeks), no GROUP BY."""
    for db in (paper_db, messy_db):
        main, span, *rest = _selects(db)
        assert len(rest) == 1 and all("GROUP BY" in q for q in [main, *rest])
        assert "outcome" not in main.replace("trials.", "")
        assert all(f"trials.{c}" in main for c in ("success", "tags", "stages"))
        assert "GROUP BY" not in span and "min(" in span and "max(" in span


@pytest.mark.slow
def test_paired_counts_and_mcnemar(paper_db):
    store = open_store(paper_db)
    with store.session() as s:
        agg = aggregate(s, [1], stages=False, paired={1: ("pi0", ["evo0"])})
        report = collect_report(
            ReportQueries(s),
            ReportQueries(s).campaigns([1]),
            baseline=None,
            rng=np.random.default_rng(0),
        )
    # successes at the first k initial conditions: pairs are nested, discordant = k1 - k0
    assert agg.pairs[(1, "peg_in_hole", None, None, "evo0", "pi0")] == (3, 7, 0, 5)
    comp = next(c for c in report.comparisons if c.task == "peg_in_hole")
    pairs = [(True, True)] * 3 + [(True, False)] * 7 + [(False, False)] * 5
    assert comp.paired_p == pytest.approx(stats.mcnemar_exact(pairs)) and comp.paired_n == 15
    ring = next(c for c in report.comparisons if c.task == "centering")
    assert ring.paired_p is None  # McNemar is for binary outcomes only


def test_report_values_from_sql(paper_db):
    store = open_store(paper_db)
    with store.session() as s:
        report = collect_report(
            ReportQueries(s),
            ReportQueries(s).campaigns(None),
            baseline=None,
            rng=np.random.default_rng(0),
        )
    idx = report.index()
    for task, counts in PAPER.items():
        for policy, k in counts.items():
            c = idx[("evo0-realworld", (task, None, None), policy, "success")]
            assert (c.k, c.n) == (k, {"can_shelf": 10, "transparent": 20}.get(task, 15))
            assert (c.ci_low, c.ci_high) == pytest.approx(stats.wilson(c.k, c.n))
    ring = idx[("evo0-realworld", ("centering", None, None), "evo0", "score")]
    assert ring.value == pytest.approx(np.mean(RINGS["evo0"]))
    assert ring.percent_of_max == pytest.approx(100 * np.mean(RINGS["evo0"]) / 5)
    assert ring.k is None and ring.ci_low < ring.value < ring.ci_high
    dist = next(d for d in report.distributions if d.policy == "pi0")
    assert dict(dist.counts) == dict(Counter(RINGS["pi0"]))


@pytest.mark.slow
def test_labels_mark_test_doubles(messy_db):
    store = open_store(messy_db)
    with store.session() as s:
        report = collect_report(
            ReportQueries(s),
            ReportQueries(s).campaigns(None),
            baseline=None,
            rng=np.random.default_rng(0),
        )
    info = report.tables[0]
    assert info.labels == {"pi0": "pi0 ← scripted:noisy", "evo0": "evo0"}
    assert {c.label for c in report.cells if c.policy == "pi0"} == {"pi0 ← scripted:noisy"}
    assert report.provenance["protocols"][0]["bindings"] == {"pi0": ["scripted:noisy?depth_mm=20"]}


def test_large_ring_cells_use_the_histogram_path():
    """Above the bootstrap size the ring statistics come from the histogram (no O(n^2))."""
    from evo0_eval.stats import rings_large as ring_large

    hist1, hist0 = {5: 900, 3: 700, 0: 400}, {5: 600, 3: 800, 0: 600}
    mean, low, high = ring_large.mean_ci(hist1)
    x = np.repeat([5, 3, 0], [900, 700, 400])
    assert mean == pytest.approx(x.mean())
    half = 1.96 * x.std(ddof=1) / np.sqrt(x.size)
    assert (low, high) == pytest.approx((x.mean() - half, x.mean() + half), rel=1e-3)
    res = ring_large.compare(hist1, hist0)
    from scipy.stats import brunnermunzel

    y = np.repeat([5, 3, 0], [600, 800, 600])
    assert res.p_value == pytest.approx(brunnermunzel(x, y).pvalue)
    assert (
        res.diff == pytest.approx(x.mean() - y.mean())
        and res.diff_ci_low < res.diff < res.diff_ci_high
    )


@pytest.mark.slow
def test_answers_are_frozen_and_hold_no_session(messy_db):
    import dataclasses

    store = open_store(messy_db)
    with store.session() as s:
        agg = ReportQueries(s).counts([1], stages=True)
        camp = ReportQueries(s).campaigns([1])[0]
    store.close()
    cell = next(iter(agg.cells.values()))
    with pytest.raises(dataclasses.FrozenInstanceError):
        cell.n = 0  # type: ignore[misc]
    with pytest.raises(TypeError):
        cell.ring_hist[0] = 1  # type: ignore[index]
    assert camp.protocol.name == "evo0-robustness" and camp.id == 1  # usable after the session


def test_one_connection_for_the_whole_aggregate(paper_db):
    """The stage GROUP BY runs on the caller's connection: no pool checkout beside it."""
    store = open_store(paper_db)
    checkouts: list[object] = []
    event.listen(store.engine, "checkout", lambda *a: checkouts.append(a[0]))
    with store.session() as s:
        aggregate(s, [1], stages=True, paired={1: ("pi0", ["evo0"])})
    store.close()
    assert len(checkouts) == 1
