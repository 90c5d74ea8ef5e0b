"""Per-trial outcomes with their initial condition, for the sim-assisted (PPI++) estimates
of `report --sim-twin`: the estimator pairs each real trial with a twin trial of the same
cell and initial condition, which the grouped counts cannot do."""

from __future__ import annotations

from typing import NamedTuple

from sqlalchemy import select
from sqlalchemy.orm import Session

from evo0_eval.store.schema import models as m


class CellTrial(NamedTuple):
    task: str
    condition: str | None
    level: str | None
    policy: str
    initial_index: int
    seq: int
    success: bool | None
    score: int | None


def cell_trials(session: Session, campaign_id: int) -> list[CellTrial]:
    """The campaign's done trials with a current outcome, in execution order."""
    t = m.Trial
    q = (
        select(t.task, t.condition, t.level, t.policy, t.initial_index, t.seq, t.success, t.score)
        .where(t.campaign_id == campaign_id, t.status == m.DONE, t.outcome_id.is_not(None))
        .order_by(t.seq)
    )
    return [CellTrial(*row) for row in session.execute(q)]
