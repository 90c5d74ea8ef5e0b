"""The reads and the one write sequential stopping makes: scored trials of a campaign in the order their
pairs completed, the pending trials, and the decisions already taken (`decision` events).

Kept apart from `queries.py` (the report's reads) because the rule is evaluated after every
stored outcome: one indexed scan of the campaign's trials, no per-trial round trips.
The write (`rewrite_decisions`) goes through the journal's event helper like every other audited change.
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import case, func, literal, select
from sqlalchemy.orm import Session, aliased

from evo0_eval.store.schema import models as m
from evo0_eval.store.writes.journal import add_event
from evo0_eval.store.writes.lifecycle import unfinish_if_pending

WITHDRAWN = "withdrawn"  # the event that takes back a decision (event kinds are <= 16 chars)


@dataclass(frozen=True)
class ScoredTrial:
    cell: tuple[str, str | None, str | None]
    pair: int
    policy: str
    success: bool | None
    score: int | None
    order: int  # the current outcome's id: later writes have larger ids
    stages_passed: int | None = None  # read only when asked (`scored_trials(stages=True)`)


def scored_trials(session: Session, campaign_id: int, *, stages: bool = False) -> list[ScoredTrial]:
    """Every done trial with its current outcome (invalid trials never count). Its `order`
    is the id of the trial's latest *scoring* (an outcome without an amend reason): an amend
    corrects a pair in place, it does not make the pair complete later, while an undo and a
    new score do (the decision is replayed in completion order). With `stages`, each
    outcome's count of passed stages too (the betting rule's partial credit of a staged
    score; the other rules never pay for the count)."""
    scored = aliased(m.Outcome)
    scored_at = (
        select(func.max(scored.id))
        .where(scored.trial_id == m.Trial.id, scored.reason.is_(None), scored.id <= m.Outcome.id)
        .correlate(m.Trial, m.Outcome)
        .scalar_subquery()
    )
    rows = session.execute(
        select(
            m.Trial.task,
            m.Trial.condition,
            m.Trial.level,
            m.Trial.pair,
            m.Trial.policy,
            m.Outcome.success,
            m.Outcome.score,
            # only an amended current outcome needs the look-up (nearly none do)
            case(
                (m.Outcome.reason.is_(None), m.Outcome.id),
                else_=func.coalesce(scored_at, m.Outcome.id),
            ),
            _passed_stages() if stages else literal(None),
        )
        .join(m.Outcome, m.Trial.outcome_id == m.Outcome.id)
        .where(m.Trial.campaign_id == campaign_id, m.Trial.status == m.DONE)
    ).all()
    return [
        ScoredTrial((t, c, lv), pair, pol, succ, score, oid, passed)
        for t, c, lv, pair, pol, succ, score, oid, passed in rows
    ]


def _passed_stages():
    """The current outcome's passed stages, counted (a correlated scalar subquery)."""
    return (
        select(func.count(m.OutcomeStage.id))
        .where(m.OutcomeStage.outcome_id == m.Outcome.id, m.OutcomeStage.passed.is_(True))
        .correlate(m.Outcome)
        .scalar_subquery()
    )


def open_trials(session: Session, campaign_id: int) -> list[tuple[int, tuple, str, int]]:
    """(trial id, cell key, policy, pair) of every pending trial, in execution order."""
    rows = session.execute(
        select(
            m.Trial.id, m.Trial.task, m.Trial.condition, m.Trial.level, m.Trial.policy, m.Trial.pair
        )
        .where(m.Trial.campaign_id == campaign_id, m.Trial.status == m.PENDING)
        .order_by(m.Trial.seq)
    ).all()
    return [(tid, (t, c, lv), pol, pair) for tid, t, c, lv, pol, pair in rows]


def decisions(session: Session, campaign_id: int) -> list[dict]:
    """The payloads of the campaign's `decision` events, oldest first."""
    return decisions_by_campaign(session, [campaign_id]).get(campaign_id, [])


def taken_decisions(session: Session, campaign_id: int) -> dict[tuple, object]:
    """(unit, policy) -> the standing decision's label, what `status` shows per cell."""
    return {
        (d.get("unit"), d.get("policy")): d.get("decision") for d in decisions(session, campaign_id)
    }


def decisions_by_campaign(session: Session, campaign_ids: list[int]) -> dict[int, list[dict]]:
    """campaign id -> its standing decision payloads (copies: the report holds plain data):
    every `decision` event not followed by a `withdrawn` event for its (unit, policy)."""
    standing: dict[int, dict[tuple, dict]] = {}
    for ev in session.scalars(
        select(m.Event)
        .where(m.Event.campaign_id.in_(campaign_ids), m.Event.kind.in_(("decision", WITHDRAWN)))
        .order_by(m.Event.id)
    ):
        p = ev.payload or {}
        key = (p.get("unit"), p.get("policy"))
        held = standing.setdefault(ev.campaign_id, {})
        if ev.kind == WITHDRAWN:
            held.pop(key, None)
        else:
            held[key] = dict(p)
    return {cid: list(held.values()) for cid, held in standing.items() if held}


def withdrawals_by_campaign(session: Session, campaign_ids: list[int]) -> dict[int, list[dict]]:
    """campaign id -> its `withdrawn` event payloads (with `at`), oldest first."""
    out: dict[int, list[dict]] = {}
    for ev in session.scalars(
        select(m.Event)
        .where(m.Event.campaign_id.in_(campaign_ids), m.Event.kind == WITHDRAWN)
        .order_by(m.Event.id)
    ):
        out.setdefault(ev.campaign_id, []).append(
            {**dict(ev.payload or {}), "at": ev.at.isoformat() if ev.at else None}
        )
    return out


def skipped_trials(session: Session, campaign_id: int) -> list[tuple[int, int, tuple, str]]:
    """(trial id, seq, cell key, policy) of every skipped trial."""
    rows = session.execute(
        select(
            m.Trial.id, m.Trial.seq, m.Trial.task, m.Trial.condition, m.Trial.level, m.Trial.policy
        )
        .where(m.Trial.campaign_id == campaign_id, m.Trial.status == m.SKIPPED)
        .order_by(m.Trial.seq)
    ).all()
    return [(tid, seq, (t, c, lv), pol) for tid, seq, t, c, lv, pol in rows]


def rewrite_decisions(
    session: Session,
    campaign_id: int,
    *,
    withdraw: list[dict],
    decide: list[dict],
    skip: dict[int, dict],
    reopen: dict[int, dict],
    operator: str,
    lease=None,
) -> None:
    """Make the stored stopping state equal a recomputation, in one transaction with the
    lease check: a `withdrawn` event per decision that no longer holds (its payload keeps the
    old decision), a `decision` event per new one, `skipped` + a `skip` event per trial a
    decision stops (`skip`: trial id -> note), and `pending` + an `unskip` event per trial a
    withdrawn decision had stopped (`reopen`), after which a finished campaign is unfinished
    again (`lifecycle.unfinish_if_pending`). Each write checks the state it changes inside
    this transaction (a second writer that got there first makes it a no-op)."""
    if lease is not None:
        lease.check(session, "the stopping decision")
    standing = {(d.get("unit"), d.get("policy")): d for d in decisions(session, campaign_id)}
    for old in withdraw:
        key = (old.get("unit"), old.get("policy"))
        if standing.get(key) == old:
            add_event(
                session,
                campaign_id,
                None,
                WITHDRAWN,
                operator,
                {"unit": key[0], "policy": key[1], "withdrawn": old},
            )
            standing.pop(key)
    for new in decide:
        key = (new.get("unit"), new.get("policy"))
        if key not in standing:
            add_event(session, campaign_id, None, "decision", operator, new)
            standing[key] = new
    for status, after, kind, notes in (
        (m.PENDING, m.SKIPPED, "skip", skip),
        (m.SKIPPED, m.PENDING, "unskip", reopen),
    ):
        if not notes:
            continue
        for trial in session.scalars(
            select(m.Trial).where(
                m.Trial.campaign_id == campaign_id,
                m.Trial.id.in_(list(notes)),
                m.Trial.status == status,
            )
        ):
            trial.status = after
            add_event(session, campaign_id, trial.id, kind, operator, notes[trial.id])
    if reopen:
        unfinish_if_pending(session, campaign_id, operator)
    session.commit()
