"""One story per report (issue 22 items 5 and 6): every number about a comparison comes from
the rows `build_report` forms once, after the sequential results are in.

- a stopped cell's sequential p is its member of the protocol's Holm family; the family is
  printed with each member's p and where it comes from;
- the stage rows of a stopped staged cell keep their own fixed-n p, labelled descriptive
  (the audit: a `picked` row with diff -0.33 got the overall sequential p and was bolded);
- `scope: primary`: the rule's decision is the PRIMARY line, every cell comparison on the
  stopped data descriptive;
- a stored decision the current outcomes no longer give (0/10 vs 10/10 amended into 3/10 vs
  0/10 without a settle) gives the report no statistic, and is said withdrawn in the notes
  and the deviations.

Campaigns are scored through the store and `stopping.settle`, as the operator service does.
Expected values are recomputed independently (scipy's Boschloo, statsmodels' Holm)."""

from __future__ import annotations

import numpy as np
import pytest

from evo0_eval import stopping
from evo0_eval.campaign import open_campaign
from evo0_eval.protocol import load_protocol
from evo0_eval.report.collect import collect_report
from evo0_eval.report.render.sections import comparison_grid, summary_lines
from evo0_eval.scoring import Outcome
from evo0_eval.store.reads import interim
from evo0_eval.store.reads.queries import ReportQueries
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import lookups, outcome_versions
from tests.conftest import write

HEAD = """\
name: story
version: 1
seed: 3
blinding: false
policies: {baseline: pi0, compare: [evo0]}
"""


def _campaign(tmp_path, body: str):
    store = open_store(str(tmp_path / "s.db"))
    camp = open_campaign(store, load_protocol(write(tmp_path / "story.yaml", HEAD + body)))
    return store, camp


def _score(store, camp, answer) -> None:
    """Score every pending trial in plan order with `answer(trial)`, settling after each
    (a trial a decision skipped is not pending any more)."""
    with store.session() as s:
        for t in lookups.pending_trials(s, camp.id):
            s.refresh(t)
            if t.status != "pending":
                continue
            outcome_versions.record_outcome(s, t, answer(t), "ann")
            stopping.settle(
                s,
                camp.id,
                camp.protocol,
                operator="ann",
                touched=((t.task, t.condition, t.level), t.pair),
            )


def _report(store, baseline=None):
    with store.session() as s:
        source = ReportQueries(s)
        decisions = interim.decisions(s, source.campaigns(None)[0].id)
        rep = collect_report(
            source, source.campaigns(None), baseline=baseline, rng=np.random.default_rng(0)
        )
    return decisions, rep


def _boschloo(k1, n1, k0, n0) -> float:
    from scipy.stats import boschloo_exact

    if k1 + k0 in (0, n1 + n0):
        return 1.0
    return float(boschloo_exact([[k1, k0], [n1 - k1, n0 - k0]], alternative="two-sided").pvalue)


def _holm(ps: list[float]) -> list[float]:
    from statsmodels.stats.multitest import multipletests

    return [float(x) for x in multipletests(ps, alpha=0.05, method="holm")[1]]


STAGED = """\
stopping: {rule: anytime, n_max: 10}
tasks:
  - id: can
    title: Can
    instruction: pick and place
    trials: 10
    score: {kind: stages, stages: [picked, placed]}
"""


def _staged_answer(t) -> Outcome:
    """pi0 always picks and never places; evo0 picks and places, except every third pair
    where it does neither: evo0 is behind on `picked`, ahead on overall success."""
    if t.policy == "pi0":
        return Outcome(success=False, stages=(True, False))
    both = t.pair % 3 != 1
    return Outcome(success=both, stages=(both, both))


def test_stage_rows_of_a_stopped_cell_keep_their_fixed_n_p(tmp_path):
    store, camp = _campaign(tmp_path, STAGED)
    _score(store, camp, _staged_answer)
    (d,), rep = _report(store)
    store.close()
    assert d["decision"] == "better"
    rows = {c.metric: c for c in rep.comparisons}
    picked, placed = rows["picked"], rows["placed"]
    assert picked.diff < 0 < placed.diff
    # the decided row (overall success = the last stage) takes the sequential p
    assert placed.p_value == d["p_value"] and placed.test.startswith("sequential anytime")
    # the stage row keeps its own fixed-n p, is descriptive, never adjusted or bolded
    expected = _boschloo(picked.k1, picked.n1, picked.k0, picked.n0)
    assert picked.p_value == pytest.approx(expected, abs=1e-12)
    assert picked.p_adjusted is None and picked.test.startswith("boschloo")
    assert picked.role == "descriptive" and picked.p_source == "descriptive"
    grid = comparison_grid(rep, rep.tables[0])
    (picked_row,) = [r for r in grid.rows if r.cells[1].text == "picked"]
    assert not any(c.bold for c in picked_row.cells)
    assert not any("picked" in s.text and s.verdict in ("better", "worse") for s in rep.summary)
    # it stays in the declared family at p = 1: stopping cannot shrink the family
    members = {m[0]: m for m in rep.tables[0].family_members}
    assert members["can:picked:evo0 vs pi0"][1] == 1.0
    assert members["can:placed:evo0 vs pi0"][1:] == (d["p_value"], "sequential")


THREE = """\
stopping: {rule: anytime, n_max: 10}
tasks:
  - {id: a, title: A, instruction: a, trials: 10}
  - {id: b, title: B, instruction: b, trials: 10, stopping: {rule: none}}
  - {id: c, title: C, instruction: c, trials: 10, stopping: {rule: none}}
"""


def _three_answer(t) -> Outcome:
    if t.task == "a":  # evo0 wins every pair: the rule stops the cell early
        return Outcome(success=t.policy == "evo0")
    if t.task == "b":  # 7/10 vs 2/10
        return Outcome(success=t.pair < (7 if t.policy == "evo0" else 2))
    return Outcome(success=t.pair < 5)  # 5/10 vs 5/10


def test_a_stopped_cell_carries_its_sequential_p_into_the_protocols_holm_family(tmp_path):
    store, camp = _campaign(tmp_path, THREE)
    _score(store, camp, _three_answer)
    (d,), rep = _report(store)
    store.close()
    assert d["decision"] == "better" and d["pairs"] < 10
    rows = {c.task: c for c in rep.comparisons}
    fixed = {t: _boschloo(r.k1, r.n1, r.k0, r.n0) for t, r in rows.items()}
    # the family holds the stopped cell with its sequential p, the others with their own
    assert rows["a"].p_value == d["p_value"] != pytest.approx(fixed["a"])
    want = _holm([d["p_value"], fixed["b"], fixed["c"]])
    assert [rows[t].p_adjusted for t in "abc"] == pytest.approx(want, rel=1e-9)
    members = rep.tables[0].family_members
    assert [(m[1], m[2]) for m in members] == [
        (d["p_value"], "sequential"),
        (pytest.approx(fixed["b"]), "fixed-n"),
        (pytest.approx(fixed["c"]), "fixed-n"),
    ]
    # one story: the sentence, the bold and the JSON all say what the rows say
    note = next(n for n in comparison_grid(rep, rep.tables[0]).notes if "Family:" in n)
    assert "sequential)" in note and "fixed-n)" in note
    data = rep.to_dict()
    assert data["tables"][0]["adjustment"]["members"][0]["p_source"] == "sequential"
    a_json = next(c for c in data["comparisons"] if c["task"] == "a")
    assert a_json["p_adjusted"] == rows["a"].p_adjusted and a_json["p_source"] == "sequential"
    for s in rep.summary:
        if "a success" in s.text:
            assert f"Holm p = {rows['a'].p_adjusted:.3g}" in s.text


PRIMARY = """\
stopping: {rule: anytime, n_max: 10, scope: primary}
tasks:
  - {id: a, title: A, instruction: a, trials: 6}
  - {id: b, title: B, instruction: b, trials: 6}
"""


def test_scope_primary_gives_the_sequential_result_as_primary(tmp_path):
    store, camp = _campaign(tmp_path, PRIMARY)
    _score(store, camp, lambda t: Outcome(success=t.policy == "evo0"))
    (d,), rep = _report(store)
    store.close()
    assert d["unit"] == "primary" and d["decision"] == "better"
    (pooled,) = rep.pooled
    assert pooled.p_value == d["p_value"] and pooled.role == "primary"
    assert pooled.test.startswith("sequential anytime") and pooled.p_source == "sequential"
    assert all(c.role == "descriptive" and c.p_adjusted is None for c in rep.comparisons)
    primary = [s for s in rep.summary if s.scope.startswith("primary")]
    assert [s.verdict for s in primary] == ["better"]
    assert "sequential anytime" in primary[0].text
    assert not any(s.scope.startswith("secondary") and s.verdict == "better" for s in rep.summary)
    assert any(line.startswith("[story] PRIMARY:") for line in summary_lines(rep))


DECIDE = """\
stopping: {{rule: {rule}, n_max: 10}}
tasks:
  - {{id: pick, title: Pick, instruction: pick it, trials: 10}}
"""


@pytest.mark.parametrize("rule", ["anytime", "group-sequential"])
def test_a_stale_stored_decision_gives_no_statistic_and_is_said_withdrawn(tmp_path, rule):
    """0/10 vs 10/10 decided; amendments written without a settle (an older version's
    store, or a crash between the two) turn the data into 3/10 vs 0/10: the report
    recomputes the decision from the stored outcomes, never quotes the stored one."""
    store, camp = _campaign(tmp_path, DECIDE.format(rule=rule))
    _score(store, camp, lambda t: Outcome(success=t.policy == "evo0"))
    with store.session() as s:
        (stale,) = interim.decisions(s, camp.id)
        for t in list(lookups.pending_trials(s, camp.id)):
            s.refresh(t)
        trials = s.query(m.Trial).filter_by(campaign_id=camp.id).all()
        for t in trials:
            if t.status == "skipped":  # score the trials the decision skipped, too
                t.status = "pending"
        s.flush()
        for t in trials:
            win = t.policy == "pi0" and t.pair < 3
            if t.status == "pending":
                outcome_versions.record_outcome(s, t, Outcome(success=win), "ann")
            else:
                outcome_versions.amend(s, t, Outcome(success=win), "audit", "ann")
    _, rep = _report(store)
    store.close()
    assert stale["decision"] == "better"
    (row,) = rep.comparisons
    assert (row.k1, row.n1, row.k0, row.n0) == (0, 10, 3, 10)
    # the rule, replayed over the current outcomes, ran to n_max: its own (not resolved)
    # result is the row's, not the stale decision's p 2e-5 and interval [+1, +1]
    assert row.p_value != stale["p_value"] and row.p_value > 0.05
    assert row.diff == pytest.approx(-0.3)
    if stale["ci"]:
        assert (row.diff_ci_low, row.diff_ci_high) != tuple(stale["ci"])
    assert (row.diff_ci_low, row.diff_ci_high) != (1.0, 1.0)
    assert any("withdrawn" in n and "no longer follows" in n for n in rep.notes)
    assert [d.kind for d in rep.deviations if d.kind == "decision_withdrawn"] == [
        "decision_withdrawn"
    ]
    assert not any(s.verdict == "better" for s in rep.summary)


def test_a_decision_withdrawn_by_an_amend_is_a_deviation(tmp_path):
    """The store withdrew the decision (amend, then settle, as the operator service does):
    the report quotes no sequential result and lists the withdrawal among the deviations."""
    store, camp = _campaign(tmp_path, DECIDE.format(rule="anytime"))
    _score(store, camp, lambda t: Outcome(success=t.policy == "evo0"))
    with store.session() as s:
        (decided,) = interim.decisions(s, camp.id)
        first = next(
            t
            for t in s.query(m.Trial).filter_by(campaign_id=camp.id, policy="evo0")
            if t.status == "done"
        )
        outcome_versions.amend(s, first, Outcome(success=False), "video review", "ann")
        stopping.settle(s, camp.id, camp.protocol, operator="ann", cell=("pick", None, None))
        assert interim.decisions(s, camp.id) == []
    _, rep = _report(store)
    store.close()
    (row,) = rep.comparisons
    assert not row.test.startswith("sequential") and row.p_value != decided["p_value"]
    (dev,) = [d for d in rep.deviations if d.kind == "decision_withdrawn"]
    assert "withdrawn" in dev.text and "undone or amended" in dev.text
