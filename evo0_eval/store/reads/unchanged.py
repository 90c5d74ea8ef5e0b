"""Disturbance cells that changed nothing: a disturbance whose scored outcomes equal the base
cell's trial for trial says the twin's disturbance may be too weak (or the policy blind to
it), and the report says so. Its own module because it joins a campaign's cells against its
base cell, a query no other report read makes.
"""

from __future__ import annotations

from sqlalchemy import Integer, and_, case, cast, func, select
from sqlalchemy.orm import Session

from evo0_eval.store.schema import models as m


def unchanged_cells(
    session: Session, campaign_id: int, base_condition: str
) -> list[tuple[str, str | None, str | None, str, int]]:
    """Disturbance cells whose scored outcomes equal the base cell's trial for trial, as
    (task, condition, level, policy, trials): the same initial conditions, each scored once
    on both sides, with the same success. A disturbance that changes nothing for a policy
    says the twin's disturbance may be too weak (or the policy blind to it); the report says
    so. Two GROUP BYs (per-cell counts, and a join on the base cell's initial conditions),
    never one row per trial."""
    t, o = m.Trial, m.Outcome
    keys = (t.task, t.condition, t.level, t.policy)
    scored = and_(t.campaign_id == campaign_id, t.status == m.DONE, o.success.is_not(None))
    counts = {
        tuple(row[:4]): (int(row[4]), int(row[5]))
        for row in session.execute(
            select(*keys, func.count(), func.count(t.initial_index.distinct()))
            .select_from(t)
            .join(o, o.id == t.outcome_id)
            .where(scored)
            .group_by(*keys)
        )
    }
    # the base cell's outcomes as a derived table: the join below is then a hash (PostgreSQL)
    # or automatic-index (SQLite) lookup per trial, not a scan of the base cell per trial
    # (grouped, so SQLite materialises it instead of flattening it into a nested loop)
    base = (
        select(t.task, t.policy, t.initial_index, func.max(cast(o.success, Integer)).label("s"))
        .select_from(t)
        .join(o, o.id == t.outcome_id)
        .where(scored, t.condition == base_condition)
        .group_by(t.task, t.policy, t.initial_index)
        .subquery()
    )
    same = session.execute(
        select(
            *keys, func.count(), func.sum(case((cast(o.success, Integer) == base.c.s, 1), else_=0))
        )
        .select_from(t)
        .join(o, o.id == t.outcome_id)
        .join(
            base,
            and_(
                base.c.task == t.task,
                base.c.policy == t.policy,
                base.c.initial_index == t.initial_index,
            ),
        )
        .where(scored, t.condition != base_condition)
        .group_by(*keys)
    )
    out = []
    for task, cond, level, policy, joined, equal in same:
        n, distinct = counts.get((task, cond, level, policy), (0, 0))
        at_base = next(
            (v for k, v in counts.items() if (k[0], k[1], k[3]) == (task, base_condition, policy)),
            (0, 0),
        )
        if 0 < n == distinct == joined == int(equal or 0) == at_base[0] == at_base[1]:
            out.append((task, cond, level, policy, n))
    return sorted(out, key=lambda r: (r[0], r[1] or "", r[2] or "", r[3]))
