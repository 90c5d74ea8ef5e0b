"""What the `identity` events say (store.writes.identities): per policy, the fingerprint a
campaign first saw and every one recorded since. Stored only: a blinded campaign's views
never show them (docs/identity-and-metrics.md)."""

from __future__ import annotations

from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import select
from sqlalchemy.orm import Session

from evo0_eval.store.schema import models as m
from evo0_eval.store.writes.identities import IDENTITY


@dataclass(frozen=True)
class IdentitySeen:
    """One recorded metadata fingerprint of a policy's server."""

    event_id: int
    policy: str
    binding: str
    fingerprint: str
    checkpoint: str | None
    face: str
    changed: bool
    allowed: bool
    at: datetime


def identities(session: Session, campaign_id: int) -> list[IdentitySeen]:
    """Every identity event of the campaign, oldest first."""
    rows = session.execute(
        select(m.Event.id, m.Event.payload, m.Event.operator, m.Event.at)
        .where(m.Event.campaign_id == campaign_id, m.Event.kind == IDENTITY)
        .order_by(m.Event.id)
    ).all()
    out = []
    for event_id, payload, face, at in rows:
        p = payload or {}
        out.append(
            IdentitySeen(
                event_id,
                str(p.get("policy", "")),
                str(p.get("binding", "")),
                str(p.get("fingerprint", "")),
                p.get("checkpoint"),
                face,
                bool(p.get("changed")),
                bool(p.get("allowed")),
                at,
            )
        )
    return out


def first_identities(session: Session, campaign_id: int) -> dict[str, IdentitySeen]:
    """Per policy, the first fingerprint the campaign recorded: what every later one is
    compared with (a change refused once stays refused when the run is resumed)."""
    first: dict[str, IdentitySeen] = {}
    for seen in identities(session, campaign_id):
        first.setdefault(seen.policy, seen)
    return first
