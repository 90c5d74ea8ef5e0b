"""What the store's review reads hand the report: plain, frozen values (no Session, no
SQLAlchemy import), as `counts` is for the cell counts, so `report/` can build the rater
agreement section and a rater-primary analysis from data it cannot write back through."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import NamedTuple

from evo0_eval.store.reads.counts import Aggregates, frozen_map

Score = tuple[bool | None, int | None, tuple[bool, ...] | None]  # success, score, stages


class ReviewPair(NamedTuple):
    """One reviewed trial: the operator's current score beside the rater's. `stale` is true
    when the operator's outcome was amended after the review was typed."""

    campaign_id: int
    trial_id: int
    task: str
    condition: str | None
    level: str | None
    rater: str
    operator: str | None
    first: Score
    second: Score
    stale: bool


@dataclass(frozen=True)
class Coverage:
    """How much of a campaign its primary rater reviewed."""

    campaign_id: int
    rater: str
    done: int  # done trials
    reviewed: int  # of them, reviewed by the rater
    unreviewed: tuple[int, ...] = ()  # trial ids, the first few

    @property
    def missing(self) -> int:
        return self.done - self.reviewed


def with_campaign(agg: Aggregates, campaign_id: int, other: Aggregates) -> Aggregates:
    """`agg` with everything of `campaign_id` taken from `other` (its rater-primary counts);
    the failure-tag counts of that campaign are dropped (tags are the operator's)."""

    def keep(d) -> dict:
        return {k: v for k, v in d.items() if k[0] != campaign_id}

    return replace(
        agg,
        cells=frozen_map(keep(agg.cells) | dict(other.cells)),
        spans=frozen_map(
            {k: v for k, v in agg.spans.items() if k != campaign_id} | dict(other.spans)
        ),
        pairs=frozen_map(keep(agg.pairs) | dict(other.pairs)),
        paired_skipped=agg.paired_skipped - {campaign_id},
        failure_tags=tuple(r for r in agg.failure_tags if r[0] != campaign_id),
    )
