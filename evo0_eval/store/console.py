"""Reads the web console needs beyond the operator session's: the start time of the
running trial, a trial's previous (undone) outcome to pre-fill, and an outcome by its
submission key (a replayed POST returns what the first one stored)."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import select
from sqlalchemy.orm import Session

from evo0_eval.store import models as m


def started_at(session: Session, trial_id: int) -> datetime | None:
    """When the trial's last `start` event was recorded (None if it never started)."""
    return session.scalar(select(m.Event.at).where(
        m.Event.trial_id == trial_id, m.Event.kind == "start")
        .order_by(m.Event.id.desc()).limit(1))


def latest_outcome(session: Session, trial_id: int) -> m.Outcome | None:
    """The trial's newest outcome version, current or undone (the audit keeps it)."""
    return session.scalars(select(m.Outcome).where(m.Outcome.trial_id == trial_id)
                           .order_by(m.Outcome.version.desc()).limit(1)).first()


def outcome_with_key(session: Session, trial_id: int, key: str) -> m.Outcome | None:
    """The trial's outcome stored under submission `key`, if one was (a trial has a few
    versions at most, so the JSON field is compared here, the same on every dialect)."""
    rows = session.scalars(select(m.Outcome).where(m.Outcome.trial_id == trial_id)
                           .order_by(m.Outcome.version.desc()))
    return next((o for o in rows if (o.extra or {}).get("key") == key), None)


def last_undo(session: Session, campaign_id: int) -> m.Event | None:
    return session.scalars(select(m.Event).where(
        m.Event.campaign_id == campaign_id, m.Event.kind == "undo")
        .order_by(m.Event.id.desc()).limit(1)).first()
