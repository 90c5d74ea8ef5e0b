"""The store side of structural blinding: the `unblind` event and what a redactor needs
(every policy URI a campaign stored). The rule itself lives in `evo0_eval.blinding`."""

from __future__ import annotations

from sqlalchemy import select
from sqlalchemy.orm import Session

from evo0_eval.store.schema import models as m
from evo0_eval.store.writes.journal import add_event
from evo0_eval.store.writes.lookups import count_status


def record_unblind(session: Session, campaign: m.Campaign, operator: str, reason: str) -> m.Event:
    """Reveal a campaign's policies before it finishes: an `unblind` event (who, when, why)."""
    event = add_event(
        session,
        campaign.id,
        None,
        "unblind",
        operator,
        {"reason": reason, "pending": count_status(session, campaign.id, m.PENDING)},
    )
    session.commit()
    return event


def campaign_bindings(session: Session, campaign_id: int) -> set[str]:
    """Every policy URI stored on a campaign's trials (sim runs record theirs)."""
    return set(
        session.scalars(
            select(m.Trial.binding)
            .distinct()
            .where(m.Trial.campaign_id == campaign_id, m.Trial.binding.is_not(None))
        )
    )


def unblind_event(session: Session, campaign_id: int) -> m.Event | None:
    """The first `unblind` event of a campaign, if any."""
    return session.scalars(
        select(m.Event)
        .where(m.Event.campaign_id == campaign_id, m.Event.kind == "unblind")
        .order_by(m.Event.id)
        .limit(1)
    ).first()


def arm_order(session: Session, campaign_id: int) -> str:
    """How the campaign's arms were ordered, as its `created` event recorded it; campaigns
    created before the event said so were ordered by their seed."""
    from evo0_eval.schedule.planner import ORDER_SEED

    payload = session.scalar(
        select(m.Event.payload)
        .where(m.Event.campaign_id == campaign_id, m.Event.kind == "created")
        .order_by(m.Event.id)
        .limit(1)
    )
    order = payload.get("order") if isinstance(payload, dict) else None
    return order if isinstance(order, str) else ORDER_SEED


PLANNED_FIELDS = (
    "task",
    "condition",
    "level",
    "initial",
    "initial_index",
    "policy",
    "code",
    "pair",
)


def planned_rows(session: Session, campaign_id: int) -> list[tuple]:
    """The campaign's planned trials (replacements left out) in execution order, as
    PLANNED_FIELDS tuples: what a rebuild of its schedule must give back exactly."""
    cols = [getattr(m.Trial, f) for f in PLANNED_FIELDS]
    return [
        tuple(r)
        for r in session.execute(
            select(*cols)
            .where(m.Trial.campaign_id == campaign_id, m.Trial.replaces_id.is_(None))
            .order_by(m.Trial.seq)
        )
    ]
