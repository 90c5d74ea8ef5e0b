"""A second rater's writes: the order the rater is shown (an append-only `review_order`
event) and each review row (`models.Review`). Nothing here touches a trial or an outcome,
so a review can never change what the operator stored."""

from __future__ import annotations

from sqlalchemy.orm import Session

from evo0_eval.errors import UserError
from evo0_eval.store.schema import models as m
from evo0_eval.store.writes.journal import add_event, storable, utcnow

ORDER_KIND = "review_order"


def add_order(
    session: Session,
    campaign_id: int,
    rater: str,
    seed: int,
    slots: list[tuple[int, str]],
) -> m.Event:
    """One batch of the rater's order: (trial id, fresh code) in the order shown, with the
    seed that shuffled it. Later batches (trials completed since) follow earlier ones."""
    return add_event(
        session,
        campaign_id,
        None,
        ORDER_KIND,
        rater,
        {
            "rater": rater,
            "seed": seed,
            "trials": [t for t, _ in slots],
            "codes": [c for _, c in slots],
        },
    )


def add_review(
    session: Session,
    trial: m.Trial,
    rater: str,
    code: str,
    *,
    success: bool | None,
    score: int | None,
    stages: list[tuple[str, bool]] | None,
    notes: str = "",
    face: str = "terminal",
) -> m.Review:
    """The rater's review of a completed trial; a second review of it by the same rater is
    refused (one line), never an overwrite."""
    storable("the review", rater=rater, notes=notes)
    taken = session.query(m.Review.id).filter_by(
        campaign_id=trial.campaign_id, rater=rater, trial_id=trial.id
    )
    if taken.first() is not None:
        raise UserError(f"trial {code} was already reviewed by {rater}; nothing was stored")
    row = m.Review(
        campaign_id=trial.campaign_id,
        trial_id=trial.id,
        outcome_id=trial.outcome_id,
        rater=rater,
        code=code,
        success=success,
        score=score,
        stages=m.stages_text(stages),
        notes=notes,
        face=face,
        recorded_at=utcnow(),
    )
    session.add(row)
    session.flush()
    return row
