"""The reads and the one write sequential stopping makes: scored trials of a campaign in the order their
pairs completed, the pending trials, and the decisions already taken (`decision` events).

Kept apart from `queries.py` (the report's reads) because the rule is evaluated after every
stored outcome: one indexed scan of the campaign's trials, no per-trial round trips.
The write (`stop_unit`) goes through repo's event helper like every other audited change.
"""

from __future__ import annotations

from dataclasses import dataclass

from sqlalchemy import select
from sqlalchemy.orm import Session

from evo0_eval.store import models as m
from evo0_eval.store.repo import add_event


@dataclass(frozen=True)
class ScoredTrial:
    cell: tuple[str, str | None, str | None]
    pair: int
    policy: str
    success: bool | None
    score: int | None
    order: int  # the current outcome's id: later writes have larger ids


def scored_trials(session: Session, campaign_id: int) -> list[ScoredTrial]:
    """Every done trial with its current outcome (invalid trials never count)."""
    rows = session.execute(
        select(m.Trial.task, m.Trial.condition, m.Trial.level, m.Trial.pair, m.Trial.policy,
               m.Outcome.success, m.Outcome.score, m.Outcome.id)
        .join(m.Outcome, m.Trial.outcome_id == m.Outcome.id)
        .where(m.Trial.campaign_id == campaign_id, m.Trial.status == m.DONE)).all()
    return [ScoredTrial((t, c, lv), pair, pol, succ, score, oid)
            for t, c, lv, pair, pol, succ, score, oid in rows]


def open_trials(session: Session, campaign_id: int) -> list[tuple[int, tuple, str, int]]:
    """(trial id, cell key, policy, pair) of every pending trial, in execution order."""
    rows = session.execute(
        select(m.Trial.id, m.Trial.task, m.Trial.condition, m.Trial.level, m.Trial.policy,
               m.Trial.pair)
        .where(m.Trial.campaign_id == campaign_id, m.Trial.status == m.PENDING)
        .order_by(m.Trial.seq)).all()
    return [(tid, (t, c, lv), pol, pair) for tid, t, c, lv, pol, pair in rows]


def decisions(session: Session, campaign_id: int) -> list[dict]:
    """The payloads of the campaign's `decision` events, oldest first."""
    return decisions_by_campaign(session, [campaign_id]).get(campaign_id, [])


def decisions_by_campaign(session: Session, campaign_ids: list[int]) -> dict[int, list[dict]]:
    """campaign id -> its decision payloads (copies: the report holds plain data)."""
    out: dict[int, list[dict]] = {}
    for ev in session.scalars(select(m.Event).where(
            m.Event.campaign_id.in_(campaign_ids), m.Event.kind == "decision")
            .order_by(m.Event.id)):
        out.setdefault(ev.campaign_id, []).append(dict(ev.payload))
    return out


def skipped_trials(session: Session, campaign_id: int) -> list[tuple[int, int, tuple, str]]:
    """(trial id, seq, cell key, policy) of every skipped trial."""
    rows = session.execute(
        select(m.Trial.id, m.Trial.seq, m.Trial.task, m.Trial.condition, m.Trial.level,
               m.Trial.policy)
        .where(m.Trial.campaign_id == campaign_id, m.Trial.status == m.SKIPPED)
        .order_by(m.Trial.seq)).all()
    return [(tid, seq, (t, c, lv), pol) for tid, seq, t, c, lv, pol in rows]


def stop_unit(session: Session, campaign_id: int, decision: dict, skip: list[int],
              operator: str, lease=None) -> int | None:
    """Write a sequential-stopping decision and skip the stopped unit's remaining trials, in
    one transaction with the lease check: a `decision` event (its payload names the unit and
    the compared policy) and, per trial, status `skipped` plus a `skip` event with the rule
    and its statistic. Idempotent: a unit already decided (a crash after the decision, a
    second run) writes nothing and returns None; else the number of trials skipped."""
    if lease is not None:
        lease.check(session, f"the stopping decision of {decision.get('unit')}")
    for ev in session.scalars(select(m.Event).where(
            m.Event.campaign_id == campaign_id, m.Event.kind == "decision")):
        if (ev.payload.get("unit"), ev.payload.get("policy")) == (decision.get("unit"),
                                                                   decision.get("policy")):
            session.commit()
            return None
    add_event(session, campaign_id, None, "decision", operator, decision)
    trials = session.scalars(select(m.Trial).where(
        m.Trial.campaign_id == campaign_id, m.Trial.id.in_(skip),
        m.Trial.status == m.PENDING)).all() if skip else []
    note = {k: decision.get(k) for k in ("unit", "policy", "rule", "statistic", "pairs",
                                         "decision")}
    for trial in trials:
        trial.status = m.SKIPPED
        add_event(session, campaign_id, trial.id, "skip", operator, note)
    session.commit()
    return len(trials)
