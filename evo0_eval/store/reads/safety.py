"""What the safety events say (store.writes.safety_events): whether the robot is stopped
now, whether it was stopped during a trial, and the counts per trial and per cell/policy."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from evo0_eval.store.schema import models as m
from evo0_eval.store.writes.safety_events import COUNTS, RESUME, STOP
from evo0_eval.textsafe import visible

COUNTED = ("chunks", "clamped", "held", "stopped")


@dataclass(frozen=True)
class Stop:
    """The stop in force: the `estop` event not yet followed by an `estop_resume`."""

    event_id: int
    trial_id: int | None
    reason: str
    source: str
    who: str
    at: datetime


def stop_in_force(session: Session, campaign_id: int) -> Stop | None:
    """The campaign's newest stop when no resume came after it, else None (two indexed
    lookups: the router asks whenever the campaign got a new event)."""

    def newest(kind: str) -> int | None:  # max(id) on (campaign_id, kind): one index probe
        return session.scalar(
            select(func.max(m.Event.id)).where(
                m.Event.campaign_id == campaign_id, m.Event.kind == kind
            )
        )

    stop_id = newest(STOP)
    if stop_id is None:
        return None
    resume_id = newest(RESUME)
    if resume_id is not None and resume_id > stop_id:
        return None
    last = session.execute(
        select(
            m.Event.id,
            m.Event.kind,
            m.Event.trial_id,
            m.Event.payload,
            m.Event.operator,
            m.Event.at,
        ).where(m.Event.id == stop_id)
    ).one()
    payload = last.payload or {}
    return Stop(
        last.id,
        last.trial_id,
        visible(str(payload.get("reason", ""))),
        str(payload.get("source", "")),
        last.operator,
        last.at,
    )


def stopped_during(session: Session, campaign_id: int, trial_id: int) -> str | None:
    """The reason of the first stop recorded while `trial_id` ran, or None: the operator's
    face marks such a trial invalid at its next action, as for a router fault."""
    payload = session.scalars(
        select(m.Event.payload)
        .where(
            m.Event.campaign_id == campaign_id,
            m.Event.trial_id == trial_id,
            m.Event.kind == STOP,
        )
        .order_by(m.Event.id)
        .limit(1)
    ).first()
    return None if payload is None else visible(str((payload or {}).get("reason", "")))


def trial_counts(session: Session, campaign_ids: list[int]) -> dict[int, dict]:
    """Per trial: the latest `safety` record (cumulative, so the latest is the whole) and
    `stopped`, the stops recorded while it ran (`estop` events, from any face)."""
    rows = session.execute(
        select(m.Event.trial_id, m.Event.payload)
        .where(m.Event.campaign_id.in_(campaign_ids), m.Event.kind == COUNTS)
        .order_by(m.Event.id)
    ).all()
    out = {tid: dict(p or {}) for tid, p in rows if tid is not None}
    stops = session.execute(
        select(m.Event.trial_id, func.count())
        .where(
            m.Event.campaign_id.in_(campaign_ids),
            m.Event.kind == STOP,
            m.Event.trial_id.is_not(None),
        )
        .group_by(m.Event.trial_id)
    ).all()
    for tid, n in stops:
        if tid is not None:  # the query's filter; for the type checker
            out.setdefault(tid, {"trial": tid})["stopped"] = int(n)
    return out


@dataclass(frozen=True)
class SafetyCell:
    """One campaign cell and policy's safety counts over its trials with a record."""

    campaign_id: int
    task: str
    condition: str | None
    level: str | None
    policy: str
    trials: int  # trials with a safety record
    touched: int  # of them, trials with any clamp, hold or stop
    chunks: int
    clamped: int
    held: int
    stopped: int
    violations: tuple[tuple[str, int], ...]  # (kind, chunks), most frequent first


def cell_counts(session: Session, campaign_ids: list[int]) -> list[SafetyCell]:
    """Per campaign, cell and policy (every trial with a record, valid or invalid: a stop
    invalidates its trial, and it must still count against the policy that caused it)."""
    records = trial_counts(session, campaign_ids)
    if not records:
        return []
    t = m.Trial
    rows = session.execute(
        select(t.id, t.campaign_id, t.task, t.condition, t.level, t.policy).where(
            t.id.in_(list(records))
        )
    ).all()
    sums: dict[tuple, dict] = {}
    for tid, cid, task, cond, level, policy in rows:
        rec = records[tid]
        acc = sums.setdefault(
            (cid, task, cond, level, policy), {"trials": 0, "touched": 0, "kinds": {}}
        )
        acc["trials"] += 1
        acc["touched"] += int(any(int(rec.get(k, 0)) for k in COUNTED[1:]))
        for k in COUNTED:
            acc[k] = acc.get(k, 0) + int(rec.get(k, 0))
        for kind, n in (rec.get("violations") or {}).items():
            acc["kinds"][kind] = acc["kinds"].get(kind, 0) + int(n)
    return [
        SafetyCell(
            campaign_id=key[0],
            task=key[1],
            condition=key[2],
            level=key[3],
            policy=key[4],
            trials=acc["trials"],
            touched=acc["touched"],
            chunks=acc.get("chunks", 0),
            clamped=acc.get("clamped", 0),
            held=acc.get("held", 0),
            stopped=acc.get("stopped", 0),
            violations=tuple(sorted(acc["kinds"].items(), key=lambda kv: (-kv[1], kv[0]))),
        )
        for key, acc in sorted(sums.items(), key=lambda kv: tuple(str(x) for x in kv[0]))
    ]
