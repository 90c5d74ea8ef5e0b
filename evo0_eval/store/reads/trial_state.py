"""Reads the web console needs beyond the operator session's: the start time of the
running trial, a trial's previous (undone) outcome to pre-fill, and an outcome by its
submission key (a replayed POST returns what the first one stored)."""

from __future__ import annotations

from datetime import datetime

from sqlalchemy import select, text
from sqlalchemy.orm import Session

from evo0_eval.store.schema import models as m

RUN_KINDS = ("start", "score", "undo", "invalidate")  # the events that end or begin a rollout
_LAST_RUN_EVENT = text(
    "SELECT kind, trial_id FROM events WHERE id = (SELECT max(id) FROM ("
    + " UNION ALL ".join(
        f"SELECT max(id) AS id FROM events WHERE campaign_id = :c AND kind = '{kind}'"
        for kind in RUN_KINDS
    )
    + ") AS newest)"
)


def running_trial(session: Session, campaign_id: int) -> m.Trial | None:
    """rollouts.current_trial in one read: the trial of the campaign's latest start, score, undo
    or invalidate event when that event is a start and the trial is still pending."""
    # the newest of each kind's newest (an index lookup each, ix_events_campaign_kind): one
    # `kind IN (...) ORDER BY id DESC` visits every event of the campaign. Plain SQL, built
    # once: composing the union per call cost more than running it.
    last = session.execute(_LAST_RUN_EVENT, {"c": campaign_id}).first()
    if last is None or last.kind != "start" or last.trial_id is None:
        return None
    trial = session.get(m.Trial, last.trial_id)
    return trial if trial is not None and trial.status == m.PENDING else None


def running_since(session: Session, campaign_id: int, trial_id: int) -> datetime | None:
    """When the trial's rollout started, if its last start was not followed by a score, an
    undo or an invalidation of it (one indexed read, on the campaign's events)."""
    last = session.execute(
        select(m.Event.kind, m.Event.at)
        .where(
            m.Event.campaign_id == campaign_id,
            m.Event.trial_id == trial_id,
            m.Event.kind.in_(("start", "score", "undo", "invalidate")),
        )
        .order_by(m.Event.id.desc())
        .limit(1)
    ).first()
    return last.at if last is not None and last.kind == "start" else None


def running_start(
    session: Session, campaign_id: int, trial_id: int
) -> tuple[datetime, str | None] | None:
    """(when, which face) of the trial's running rollout: its last start, if not followed by
    a score, an undo or an invalidation of it. The face is None for a start stored before
    faces were recorded."""
    last = session.execute(
        select(m.Event.kind, m.Event.at, m.Event.payload)
        .where(
            m.Event.campaign_id == campaign_id,
            m.Event.trial_id == trial_id,
            m.Event.kind.in_(("start", "score", "undo", "invalidate")),
        )
        .order_by(m.Event.id.desc())
        .limit(1)
    ).first()
    if last is None or last.kind != "start":
        return None
    return last.at, (last.payload or {}).get("face")


def latest_outcome(session: Session, trial_id: int) -> m.Outcome | None:
    """The trial's newest outcome version, current or undone (the audit keeps it)."""
    return session.scalars(
        select(m.Outcome)
        .where(m.Outcome.trial_id == trial_id)
        .order_by(m.Outcome.version.desc())
        .limit(1)
    ).first()


def outcome_with_key(session: Session, trial_id: int, key: str) -> m.Outcome | None:
    """The trial's outcome stored under submission `key`, if one was (a trial has a few
    versions at most, so the JSON field is compared here, the same on every dialect)."""
    rows = session.scalars(
        select(m.Outcome).where(m.Outcome.trial_id == trial_id).order_by(m.Outcome.version.desc())
    )
    return next((o for o in rows if (o.extra or {}).get("key") == key), None)
