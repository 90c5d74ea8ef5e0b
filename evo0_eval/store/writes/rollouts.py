"""Rollout events the faces and the policy router share: the `start` of a rollout, the
router's per-trial `route` record, and which trial is being rolled out now (read back from
those events, so every face, and a restarted console, agree on it).

These events change no trial or outcome; they are what the router and the console read to
know where the operator is.
"""

from __future__ import annotations

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from evo0_eval.errors import UserError
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.txn import unsynced
from evo0_eval.store.writes.journal import add_event


def start_trial(
    session: Session, trial: m.Trial, operator: str, lease=None, face: str | None = None
) -> None:
    """Record that the rollout of `trial` has started (a `start` event). The policy router
    and the web console read the current trial from these events, so every face of the
    operator backend calls this when the person at the robot starts a rollout. `face`
    (terminal, console) is stored with it: a face times an outcome only from its own start,
    and a restarted console still finds it. Its commit is not synced (txn.unsynced): the
    score that follows is, and carries it to the disk."""
    unsynced(session)
    if lease is not None:
        lease.check(session, f"trial {trial.id}")
    if trial.status != m.PENDING:
        raise UserError(f"trial {trial.id} is {trial.status}; only a pending trial can start")
    payload: dict = {"seq": trial.seq} if face is None else {"seq": trial.seq, "face": face}
    add_event(session, trial.campaign_id, trial.id, "start", operator, payload)
    session.commit()


def record_route(
    session: Session, campaign_id: int, trial_id: int, payload: dict, operator: str = "router"
) -> None:
    """Append a `route` event: the policy router's per-trial call count, latency p50/p95 and
    any server fault. No lease: the router runs beside the process that holds the campaign
    (the operator session or console) and must not take it over; the event is append-only
    and changes no trial or outcome, which is all the lease protects. The lease holder acts
    on a recorded fault (invalidates the trial) with its own leased write."""
    add_event(session, campaign_id, trial_id, "route", operator, dict(payload))
    session.commit()


def current_trial(session: Session, campaign_id: int) -> m.Trial | None:
    """The trial whose rollout was started last, while it is still pending (None once it
    is scored, invalidated or undone-and-not-restarted)."""
    last = session.scalars(
        select(m.Event)
        .where(m.Event.campaign_id == campaign_id, m.Event.kind == "start")
        .order_by(m.Event.id.desc())
        .limit(1)
    ).first()
    if last is None or last.trial_id is None:
        return None
    trial = session.get(m.Trial, last.trial_id)
    if trial is None or trial.status != m.PENDING:
        return None
    later = session.scalar(
        select(func.count())
        .select_from(m.Event)
        .where(
            m.Event.campaign_id == campaign_id,
            m.Event.id > last.id,
            m.Event.kind.in_(("score", "invalidate", "undo")),
        )
    )
    return None if later else trial
