"""Row lookups the writers and every face start from: a trial or campaign by id (a missing
one is one line naming what exists), the campaigns of a database, a campaign's pending
trials and counts, its pinned protocol parsed back, and the last scored trial.

They sit beside the writes, not in `store.reads`, because the writers need them (a finish
counts the pending trials, an outcome parses the pinned protocol for its stage names) and
`store.reads` is the layer above the writes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from evo0_eval.errors import UserError
from evo0_eval.store.schema import models as m

if TYPE_CHECKING:  # the pydantic protocol loads where a function needs it, so the readers
    # that only look campaigns up (`status`) start without pydantic
    from evo0_eval.protocol.schema import Protocol


def get_trial(session: Session, trial_id: int) -> m.Trial:
    trial = session.get(m.Trial, trial_id)
    if trial is None:
        raise UserError(f"no trial {trial_id} in this database", location="TRIAL")
    return trial


def get_campaign(session: Session, campaign_id: int) -> m.Campaign:
    camp = session.get(m.Campaign, campaign_id)
    if camp is None:
        ids = ", ".join(str(i) for i in session.scalars(select(m.Campaign.id))) or "none"
        raise UserError(f"no campaign {campaign_id}; campaigns here: {ids}", location="--campaign")
    return camp


def latest_campaigns(session: Session) -> list[m.Campaign]:
    """The newest campaign of each protocol name."""
    newest = (select(func.max(m.Campaign.id)).group_by(m.Campaign.protocol_name)).scalar_subquery()
    return list(
        session.scalars(select(m.Campaign).where(m.Campaign.id.in_(newest)).order_by(m.Campaign.id))
    )


def all_campaigns(session: Session) -> list[m.Campaign]:
    return list(session.scalars(select(m.Campaign).order_by(m.Campaign.id)))


def count_status(session: Session, campaign_id: int, status: str) -> int:
    return (
        session.scalar(
            select(func.count())
            .select_from(m.Trial)
            .where(m.Trial.campaign_id == campaign_id, m.Trial.status == status)
        )
        or 0
    )


def pending_trials(session: Session, campaign_id: int) -> list[m.Trial]:
    return list(
        session.scalars(
            select(m.Trial)
            .where(m.Trial.campaign_id == campaign_id, m.Trial.status == m.PENDING)
            .order_by(m.Trial.seq)
        )
    )


def next_pending(session: Session, campaign_id: int) -> m.Trial | None:
    return session.scalars(
        select(m.Trial)
        .where(m.Trial.campaign_id == campaign_id, m.Trial.status == m.PENDING)
        .order_by(m.Trial.seq)
        .limit(1)
    ).first()


def last_scored(
    session: Session, campaign_id: int, *, station: str | None = None, cell: tuple | None = None
) -> m.Trial | None:
    """The trial whose current outcome was recorded last (what `undo` reopens); with
    `station`, the last one that station wrote, and with `cell` (task, condition, level)
    only in that cell: a station never reopens another station's trial."""
    q = (
        select(m.Trial)
        .join(m.Outcome, m.Trial.outcome_id == m.Outcome.id)
        .where(m.Trial.campaign_id == campaign_id, m.Trial.status == m.DONE)
    )
    if station is not None:
        q = q.where(m.Outcome.station == station)
    if cell is not None:
        q = q.where(
            m.Trial.task == cell[0],
            m.Trial.condition.is_not_distinct_from(cell[1]),
            m.Trial.level.is_not_distinct_from(cell[2]),
        )
    return session.scalars(
        q.order_by(m.Outcome.recorded_at.desc(), m.Outcome.id.desc()).limit(1)
    ).first()


def campaign_protocol(campaign: m.Campaign) -> Protocol:
    """Parse the pinned protocol. Not cached here: a caller that needs it per trial keeps
    the result (the operator session, the campaign handle). A pinned text that no longer
    parses (edited in the DB) is one line, not a traceback."""
    from evo0_eval.protocol.pinned import protocol_from_json

    try:
        return protocol_from_json(campaign.protocol_json)
    except (ValueError, TypeError, UserError) as exc:  # pydantic's ValidationError is a ValueError
        first = str(exc).splitlines()[0][:160] if str(exc) else type(exc).__name__
        raise UserError(
            f"campaign {campaign.id}: the protocol pinned in the database does not "
            f"parse (was protocol_json edited?): {first}"
        ) from None
