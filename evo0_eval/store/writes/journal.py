"""The audit journal: the append-only `events` row every write adds, and the two rules every
write shares, its clock and its refusal of text no database can store.

Each writer module (campaign lifecycle, outcome versions, invalidation, rollouts, reviews,
safety, identities) appends to the same journal inside its own transaction; keeping the
event and its timestamp here means every module writes them the same way without importing
one another.
"""

from __future__ import annotations

from datetime import UTC, datetime

from sqlalchemy.orm import Session

from evo0_eval.errors import UserError
from evo0_eval.store.schema import models as m
from evo0_eval.textsafe import NUL_REFUSAL, has_nul


def utcnow() -> datetime:
    return datetime.now(UTC).replace(tzinfo=None)


def storable(what: str, **texts: str | None) -> None:
    """Text a write would store, held to one rule on every database: PostgreSQL's text
    columns refuse a NUL that SQLite would keep, so it is refused on both, in one line and
    before anything is written (each face refuses it earlier, where it is typed)."""
    for name, value in texts.items():
        if has_nul(value):
            raise UserError(f"{what}: the {name} {NUL_REFUSAL}; nothing was written")


def add_event(
    session: Session,
    campaign_id: int,
    trial_id: int | None,
    kind: str,
    operator: str,
    payload: dict,
) -> m.Event:
    event = m.Event(
        campaign_id=campaign_id,
        trial_id=trial_id,
        kind=kind,
        operator=operator,
        at=utcnow(),
        payload=payload,
    )
    session.add(event)
    return event
