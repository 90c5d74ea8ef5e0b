"""Decisions follow the stored data (issue 21, item 1): a sequential-stopping decision is a
pure function of the stored current outcomes, recomputed after every write that changes one.
Undoing or amending the outcome a decision rested on withdraws it (a `withdrawn` event keeps
the old decision) and reopens its skipped trials in their planned order; scoring so the rule
fires again re-decides; the report quotes only standing decisions and says a decision was
withdrawn. Each face is driven through its own entry: the library (`stopping.settle`), the
web console's service, the terminal session (stdin) and `amend`."""

from __future__ import annotations

import json

import pytest

from evo0_eval import stopping
from evo0_eval.campaign import open_campaign
from evo0_eval.protocol import load_protocol
from evo0_eval.scoring import Outcome
from evo0_eval.store.reads import interim
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import lookups, outcome_versions
from tests.conftest import cli, write

PROTO = """\
name: follow
version: 1
seed: 5
blinding: {blind}
policies: {{baseline: pi0, compare: [evo0]}}
stopping: {{rule: anytime, n_max: 16}}
tasks:
  - {{id: pick, title: Pick, instruction: pick it, trials: 16{score}}}
  - {{id: place, title: Place, instruction: place it, trials: 2, stopping: {{rule: none}}}}
"""
RINGS = ", score: {kind: rings, max: 5}"
CELL = ("pick", None, None)


def _campaign(tmp_path, db: str, score: str = "", blind: str = "true"):
    path = write(tmp_path / "follow.yaml", PROTO.format(blind=blind, score=score))
    store = open_store(db)
    return store, open_campaign(store, load_protocol(path)), path


def _answer(trial, score: str, tie: bool, lose_pair: int | None = None):
    if trial.pair == lose_pair:
        return Outcome(success=trial.policy != "evo0")
    if score:
        return Outcome(score=3 if tie else (4 if trial.policy == "evo0" else 2))
    return Outcome(success=tie or trial.policy == "evo0")


def _score_until_stopped(
    store, camp, score="", tie=False, lose_pair: int | None = None
) -> tuple[int, list[str]]:
    """Score the pick cell in plan order until the rule stops it; (deciding trial, lines)."""
    with store.session() as s:
        for t in lookups.pending_trials(s, camp.id):
            if t.task != "pick" or t.status != m.PENDING:
                continue
            outcome_versions.record_outcome(s, t, _answer(t, score, tie, lose_pair), "ann")
            lines = stopping.settle(
                s, camp.id, camp.protocol, operator="ann", touched=(CELL, t.pair)
            )
            if any("DECIDED" in ln or "FUTILE" in ln for ln in lines):
                return t.id, lines
    raise AssertionError("the rule never stopped the cell")


def _state(store, camp):
    """(standing decisions, skipped trial ids, withdrawn payloads, pending pick trial ids
    in execution order)."""
    with store.session() as s:
        decisions = interim.decisions(s, camp.id)
        skipped = [r[0] for r in interim.skipped_trials(s, camp.id)]
        withdrawn = [
            e.payload
            for e in s.query(m.Event)
            .filter_by(campaign_id=camp.id, kind="withdrawn")
            .order_by(m.Event.id)
        ]
        pending = [t.id for t in lookups.pending_trials(s, camp.id) if t.task == "pick"]
    return decisions, skipped, withdrawn, pending


def _recomputed(store, camp) -> list[dict]:
    """The decisions a from-scratch replay of the stored outcomes gives."""
    with store.session() as s:
        return [
            st.payload(camp.protocol.policies.baseline)
            for st in stopping.states(s, camp.id, camp.protocol)
            if st.look.stopped
        ]


@pytest.mark.parametrize(
    "score, tie, word",
    [("", False, "better"), (RINGS, False, "better"), (RINGS, True, "futile")],
    ids=["binary-decided", "rings-decided", "rings-futile"],
)
def test_undo_of_the_deciding_trial_withdraws_and_rescoring_redecides(tmp_path, score, tie, word):
    store, camp, _ = _campaign(tmp_path, str(tmp_path / "t.db"), score)
    decider, _ = _score_until_stopped(store, camp, score, tie)
    (decision,), skipped, _, _ = _state(store, camp)
    assert decision["decision"] == word and skipped
    with store.session() as s:
        undone = outcome_versions.undo_last(s, camp.id, "ann")
        assert undone.id == decider
        lines = stopping.settle(s, camp.id, camp.protocol, operator="ann", cell=CELL)
    assert lines and "decision withdrawn" in lines[0] and "better" not in lines[0]  # blinded
    decisions, now_skipped, (withdrawn,), pending = _state(store, camp)
    assert decisions == [] and now_skipped == [] and withdrawn["withdrawn"] == decision
    assert set(pending) == set(skipped) | {decider}  # every skipped trial is pending again
    with store.session() as s:  # ... in their planned order: the undone one first
        seqs = [s.get(m.Trial, tid).seq for tid in pending]
        assert seqs == sorted(seqs) and pending[0] == decider
        outcome_versions.record_outcome(
            s, s.get(m.Trial, decider), _answer(s.get(m.Trial, decider), score, tie), "ann"
        )
        trial = s.get(m.Trial, decider)
        again = stopping.settle(
            s, camp.id, camp.protocol, operator="ann", touched=(CELL, trial.pair)
        )
    assert any("DECIDED" in ln or "FUTILE" in ln for ln in again)
    (redecided,), reskipped, _, _ = _state(store, camp)
    assert redecided["decision"] == word and sorted(reskipped) == sorted(skipped)
    assert [redecided] == _recomputed(store, camp)  # stored rows equal the recomputation


def test_amend_that_flips_the_outcomes_withdraws_the_decision(tmp_path):
    db = str(tmp_path / "t.db")
    store, camp, _ = _campaign(tmp_path, db)
    _score_until_stopped(store, camp)
    (decision,), skipped, _, _ = _state(store, camp)
    with store.session() as s:  # an early win of evo0 was in fact a failure
        first = next(
            t
            for t in s.query(m.Trial)
            .filter_by(campaign_id=camp.id, task="pick", status=m.DONE, policy="evo0")
            .order_by(m.Trial.seq)
        )
        first_id = first.id
    r = cli("amend", str(first_id), "--score", "n", "--reason", "misread", "--db", db)
    assert r.returncode == 0, r.stderr
    assert "decision withdrawn" in r.stdout and "better" not in r.stdout
    decisions, now_skipped, (withdrawn,), pending = _state(store, camp)
    assert decisions == [] == _recomputed(store, camp) and now_skipped == []
    assert withdrawn["withdrawn"] == decision and set(skipped) <= set(pending)
    st = json.loads(cli("status", "--db", db, "--format", "json").stdout)
    cell = next(c for c in st["cells"] if c["task"] == "pick")
    assert cell["decision"] == "continue" and cell["skipped"] == 0


def test_an_amend_that_keeps_the_outcomes_keeps_the_decision(tmp_path):
    """An amend corrects a pair in place: the pair does not complete later, so the replay
    (in completion order) and the decision stay, even where the order matters (a first pair
    that evo0 loses, then wins: moved last, the rule would fire a pair sooner)."""
    db = str(tmp_path / "t.db")
    store, camp, _ = _campaign(tmp_path, db)
    with store.session() as s:
        first = next(t for t in lookups.pending_trials(s, camp.id) if t.task == "pick").pair
    _score_until_stopped(store, camp, lose_pair=first)
    (decision,), skipped, _, _ = _state(store, camp)
    with store.session() as s:
        ids = [
            t.id for t in s.query(m.Trial).filter_by(campaign_id=camp.id, task="pick", pair=first)
        ]
    for tid in ids:
        r = cli("amend", str(tid), "--notes", "camera glare", "--reason", "note", "--db", db)
        assert r.returncode == 0, r.stderr
    decisions, now_skipped, withdrawn, _ = _state(store, camp)
    assert decisions == [decision] and now_skipped == skipped and withdrawn == []


def test_the_console_undo_withdraws_the_decision(tmp_path):
    from evo0_eval.web.serve import open_console

    store, camp, _ = _campaign(tmp_path, str(tmp_path / "t.db"))
    con = open_console(store, camp.id, "tester")
    try:
        for _ in range(40):
            nxt = con.service.next_view()
            with store.session() as s:
                trial = s.get(m.Trial, nxt["trial"])
                policy, task = trial.policy, trial.task
            assert task == "pick"
            saved = con.service.record(nxt["trial"], Outcome(success=policy == "evo0"), None, None)
            if any("DECIDED" in ln for ln in saved.outcome["stopping"]):
                break
        (decision,), skipped, _, _ = _state(store, camp)
        undone = con.service.undo()
        decisions, now_skipped, (withdrawn,), pending = _state(store, camp)
        assert decisions == [] and now_skipped == [] and withdrawn["withdrawn"] == decision
        assert set(pending) == set(skipped) | {undone["trial"]}
        assert con.service.next_view()["trial"] == undone["trial"]
    finally:
        con.lease.release()


def _typed(success: bool) -> str:
    """One trial at the terminal: Enter, the verdict, tags (asked after a failure), notes."""
    return "\ny\n\n" if success else "\nn\n\n\n"


def test_the_terminal_undo_withdraws_the_decision(tmp_path):
    """stdin: score the pick cell until it stops (the place cell is next), `undo` at the
    place trial's first prompt, score the reopened trial the same way again, then quit."""
    db = str(tmp_path / "t.db")
    store, camp, path = _campaign(tmp_path, db)
    with store.session() as s:
        order = lookups.pending_trials(s, camp.id)
    picks = [t for t in order if t.task == "pick"]
    assert order[0].task == "pick"
    seen: dict[int, int] = {}  # pair -> trials scored; all evo0 wins decide at 6 pairs
    for scored, t in enumerate(picks, start=1):  # noqa: B007  read after the loop
        seen[t.pair] = seen.get(t.pair, 0) + 1
        if sum(v == 2 for v in seen.values()) == 6:
            break
    again = t.policy == "evo0"  # the deciding trial, typed again after the undo
    stdin = "".join(_typed(t.policy == "evo0") for t in picks[:scored])
    stdin += "undo\n" + _typed(again) + "quit\n"
    r = cli("run", str(path), "--db", db, input=stdin)
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("DECIDED after") == 2 and "decision withdrawn" in r.stdout
    (decision,), skipped, (withdrawn,), _ = _state(store, camp)
    assert withdrawn["withdrawn"]["pairs"] == decision["pairs"] and skipped
    assert [decision] == _recomputed(store, camp)


def test_the_report_after_a_withdrawal_quotes_no_sequential_result(tmp_path):
    import numpy as np

    from evo0_eval.report.collect import collect_report
    from evo0_eval.store.reads.queries import ReportQueries

    store, camp, _ = _campaign(tmp_path, str(tmp_path / "t.db"), blind="false")
    _score_until_stopped(store, camp)
    with store.session() as s:
        outcome_versions.undo_last(s, camp.id, "ann")
        stopping.settle(s, camp.id, camp.protocol, operator="ann", cell=CELL)
        source = ReportQueries(s)
        rep = collect_report(
            source, source.campaigns(None), baseline=None, rng=np.random.default_rng(0)
        )
    assert not [c for c in rep.comparisons if (c.test or "").startswith("sequential")]
    assert not [n for n in rep.notes if "sequential p" in n]
    (note,) = [n for n in rep.notes if "withdrawn" in n]
    assert "better after 6 pairs was withdrawn" in note


def test_on_every_database(tmp_path, db_url):
    store, camp, _ = _campaign(tmp_path, db_url)
    try:
        _score_until_stopped(store, camp)
        with store.session() as s:
            outcome_versions.undo_last(s, camp.id, "ann")
            stopping.settle(s, camp.id, camp.protocol, operator="ann", cell=CELL)
        decisions, skipped, (withdrawn,), _ = _state(store, camp)
        assert decisions == [] and skipped == [] and withdrawn["withdrawn"]["pairs"] == 6
    finally:
        store.close()
