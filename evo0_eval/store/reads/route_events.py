"""The policy router's events read back: its latest `route` record per trial (calls,
latencies, faults), the fault that made a trial invalid, and the newest event id the router
polls to know when the running trial changed. The operator session and console read the
same records, so a server fault reaches the person at the robot.
"""

from __future__ import annotations

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from evo0_eval.store.schema import models as m
from evo0_eval.textsafe import visible


def last_event_id(session: Session, campaign_id: int) -> int:
    """The newest event id of a campaign (0 if none): every change of its running trial
    (start, score, invalidate, undo) appends an event, so the router re-reads the current
    trial only when this moved, keeping its per-call cost to one indexed lookup."""
    # Core on the session's connection: the router asks on every call, and the ORM path
    # costs several times the indexed lookup itself.
    events = m.Event.__table__
    return (
        session.connection()
        .execute(select(func.max(events.c.id)).where(events.c.campaign_id == campaign_id))
        .scalar()
        or 0
    )


def route_stats(session: Session, campaign_id: int) -> dict[int, dict]:
    """The policy router's latest (cumulative) `route` record per trial: calls, p50_ms,
    p95_ms, faults and, after a server fault, its `fault` reason."""
    rows = session.execute(
        select(m.Event.trial_id, m.Event.payload)
        .where(m.Event.campaign_id == campaign_id, m.Event.kind == "route")
        .order_by(m.Event.id)
    ).all()
    return {trial_id: dict(payload or {}) for trial_id, payload in rows if trial_id is not None}


def route_fault(session: Session, campaign_id: int, trial_id: int) -> str | None:
    """The reason the policy server failed during `trial_id`, as the router recorded it,
    or None: the operator session invalidates such a trial at its next prompt."""
    payloads = session.scalars(
        select(m.Event.payload)
        .where(
            m.Event.campaign_id == campaign_id,
            m.Event.trial_id == trial_id,
            m.Event.kind == "route",
        )
        .order_by(m.Event.id)
    ).all()
    for payload in payloads:
        if (payload or {}).get("fault"):  # the server's words: no control character (a NUL
            return visible(str(payload["fault"]))  # could not be stored as a reason)
    return None
