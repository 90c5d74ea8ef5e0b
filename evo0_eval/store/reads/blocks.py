"""Per-initial-condition outcomes for all-pairs comparisons and the Bradley-Terry ranking.

One GROUP BY per (cell, initial condition, policy): how many scored trials and how many
succeeded. `report.tables.allpairs` keeps the blocks where every policy ran exactly once
(with repeats the pairing would be ambiguous, as for the McNemar counts in `queries`).
"""

from __future__ import annotations

from sqlalchemy import case, func, select
from sqlalchemy.orm import Session

from evo0_eval.store.schema import models as m

BlockRow = tuple[str, str | None, str | None, int, str, int, int]
# (task, condition, level, initial_index, policy, scored trials, successes)


def block_query(campaign_id: int):
    t, o = m.Trial, m.Outcome
    keys = (t.task, t.condition, t.level, t.initial_index, t.policy)
    # a nullable boolean column as the WHEN condition (the stubs want a bool expression)
    return (
        select(*keys, func.count(), func.sum(case((o.success, 1), else_=0)))  # type: ignore[arg-type]  # nullable bool as WHEN
        .select_from(t)
        .join(o, o.id == t.outcome_id)
        .where(t.campaign_id == campaign_id, t.status == m.DONE, o.success.is_not(None))
        .group_by(*keys)
    )


def block_outcomes(session: Session, campaign_id: int) -> list[BlockRow]:
    return [
        (task, cond, level, int(ic), policy, int(n), int(k or 0))
        for task, cond, level, ic, policy, n, k in session.execute(block_query(campaign_id))
    ]
