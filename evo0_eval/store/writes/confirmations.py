"""The store side of announced executors: a campaign records, once, that someone confirmed the
protocol's executor command (an `executor_ok` event: who, the command, where it came from)."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from evo0_eval.store.schema import models as m
from evo0_eval.store.writes.journal import add_event

KIND = "executor_ok"  # events.kind is String(16)


def confirmation(session: Session, campaign_id: int, command: list[str]) -> m.Event | None:
    """The first confirmation of exactly `command` for the campaign, if any."""
    for event in session.scalars(
        select(m.Event)
        .where(m.Event.campaign_id == campaign_id, m.Event.kind == KIND)
        .order_by(m.Event.id)
    ):
        if isinstance(event.payload, dict) and event.payload.get("command") == list(command):
            return event
    return None


def record_confirmation(
    session: Session, campaign_id: int, operator: str, command: list[str], source: str, how: str
) -> m.Event:
    """Record that `operator` confirmed `command` (from `source`) by `how` (prompt or --yes)."""
    event = add_event(
        session,
        campaign_id,
        None,
        KIND,
        operator,
        {"command": list(command), "source": source, "how": how},
    )
    session.commit()
    return event
