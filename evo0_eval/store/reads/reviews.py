"""A second rater's reads: the order the rater is shown, which trials the rater may review
(completed, valid, scored by someone else), what the rater has reviewed, and the
operator-versus-rater pairs the report's agreement section compares. Plain values out:
`ReviewSlot` and `review_rows.ReviewPair` hold no ORM row."""

from __future__ import annotations

import json
from typing import NamedTuple

from sqlalchemy import select
from sqlalchemy.orm import Session

from evo0_eval.store.reads.review_rows import ReviewPair
from evo0_eval.store.schema import models as m
from evo0_eval.store.writes.reviews import ORDER_KIND


class ReviewSlot(NamedTuple):
    """One place in a rater's order: the trial and the fresh code it is shown under."""

    trial_id: int
    code: str


def order(session: Session, campaign_id: int, rater: str) -> list[ReviewSlot]:
    """The rater's stored order: every `review_order` batch of this rater, oldest first."""
    rows = session.scalars(
        select(m.Event.payload)
        .where(m.Event.campaign_id == campaign_id, m.Event.kind == ORDER_KIND)
        .order_by(m.Event.id)
    )
    out: list[ReviewSlot] = []
    for payload in rows:
        if (payload or {}).get("rater") == rater:
            out += [ReviewSlot(int(t), str(c)) for t, c in zip(payload["trials"], payload["codes"])]
    return out


def all_codes(session: Session, campaign_id: int) -> set[str]:
    """Every code any rater's order uses (a fresh code is unique within the campaign)."""
    rows = session.scalars(
        select(m.Event.payload).where(
            m.Event.campaign_id == campaign_id, m.Event.kind == ORDER_KIND
        )
    )
    return {str(c) for payload in rows for c in (payload or {}).get("codes", ())}


def reviewable(session: Session, campaign_id: int, rater: str) -> list[int]:
    """Trial ids a rater may review, in execution order: done, with a current outcome, and
    scored by someone else (a rater re-scoring their own trial is no second rater)."""
    t = m.Trial
    return list(
        session.scalars(
            select(t.id)
            .where(
                t.campaign_id == campaign_id,
                t.status == m.DONE,
                t.outcome_id.is_not(None),
                t.operator.is_distinct_from(rater),
            )
            .order_by(t.seq)
        )
    )


def reviewed(session: Session, campaign_id: int, rater: str) -> set[int]:
    """Trial ids this rater has reviewed."""
    r = m.Review
    return set(
        session.scalars(select(r.trial_id).where(r.campaign_id == campaign_id, r.rater == rater))
    )


def stage_values(text: str | None) -> tuple[bool, ...] | None:
    """A cached stages text (`models.stages_text`) as the passes in position order."""
    return None if not text else tuple(bool(p) for _, p in json.loads(text))


def review_pairs(session: Session, campaign_ids: list[int]) -> list[ReviewPair]:
    """Every review of the campaigns beside its trial's current outcome, in (campaign,
    rater, trial seq) order; a trial no longer done (undone since) is left out."""
    if not campaign_ids:
        return []
    t, r = m.Trial, m.Review
    q = (
        select(t, r)
        .join(r, r.trial_id == t.id)
        .where(r.campaign_id.in_(campaign_ids), t.status == m.DONE)
        .order_by(r.campaign_id, r.rater, t.seq)
    )
    out = []
    for trial, rev in session.execute(q):
        out.append(
            ReviewPair(
                trial.campaign_id,
                trial.id,
                trial.task,
                trial.condition,
                trial.level,
                rev.rater,
                trial.operator,
                (trial.success, trial.score, stage_values(trial.stages)),
                (rev.success, rev.score, stage_values(rev.stages)),
                rev.outcome_id != trial.outcome_id,
            )
        )
    return out
