"""Counts for reports, aggregated in SQL.

One GROUP BY over trials joined with their *current* outcome gives, per campaign, cell and
policy: scored trials, successes, invalid and pending trials, the ring-score histogram,
operators and the time span. Stage passes come from a second GROUP BY that starts at
`outcome_stages` (so protocols without stages cost nothing). Python only folds the grouped
rows (tens to hundreds), never one row per trial, so a million-trial campaign reports in
about the time SQLite needs to scan it.
"""

from __future__ import annotations

from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from datetime import datetime

from sqlalchemy import Integer, and_, case, cast, func, or_, select
from sqlalchemy.orm import Session

from evo0_eval.store import models as m

Key = tuple[int, str, str | None, str | None, str]  # campaign, task, condition, level, policy

PAIRED_MAX_TRIALS = 100_000
"""Paired (McNemar) counts cost one more GROUP BY per compared policy; above this many trials
in a campaign they are skipped (the report says so), keeping big reports near one scan."""


@dataclass
class CellCounts:
    campaign_id: int
    task: str
    condition: str | None
    level: str | None
    policy: str
    n: int = 0  # done trials with a current outcome
    successes: int = 0
    invalid: int = 0
    pending: int = 0
    stage_passes: dict[int, tuple[str, int]] = field(default_factory=dict)  # position -> (stage, passes)
    ring_hist: dict[int, int] = field(default_factory=dict)  # score -> trials
    bindings: set[str] = field(default_factory=set)
    published_mean: float | None = None  # reference data: a ring mean without the scores

    @property
    def key(self) -> Key:
        return (self.campaign_id, self.task, self.condition, self.level, self.policy)


@dataclass
class CampaignSpan:
    operators: set[str] = field(default_factory=set)
    first: datetime | None = None
    last: datetime | None = None
    done: int = 0
    invalid: int = 0
    pending: int = 0


@dataclass
class Aggregates:
    cells: dict[Key, CellCounts] = field(default_factory=dict)
    spans: dict[int, CampaignSpan] = field(default_factory=dict)
    # (campaign, task, condition, level, policy, baseline) -> (both, only_policy, only_base, neither)
    pairs: dict[tuple, tuple[int, int, int, int]] = field(default_factory=dict)
    paired_skipped: set[int] = field(default_factory=set)

    def cell(self, key: Key) -> CellCounts:
        if key not in self.cells:
            self.cells[key] = CellCounts(*key)
        return self.cells[key]


def aggregate(session: Session, campaign_ids: list[int], *, stages: bool = True,
              paired: dict[int, tuple[str, list[str]]] | None = None) -> Aggregates:
    """Counts for the campaigns; `paired` maps campaign id -> (baseline, compared policies)
    for the McNemar counts."""
    agg = Aggregates()
    for cid in campaign_ids:
        agg.spans[cid] = CampaignSpan()
    if not campaign_ids:
        return agg
    engine = session.get_bind()
    with ThreadPoolExecutor(max_workers=1) as pool:
        staged = (pool.submit(_stage_rows, engine, campaign_ids)
                  if stages and _separate_connections(engine) else None)
        _fold_main(session, campaign_ids, agg)
        rows = (staged.result() if staged else
                session.execute(stages_query(campaign_ids)) if stages else ())
        for cid, task, cond, level, policy, position, stage, passes in rows:
            agg.cell((cid, task, cond, level, policy)).stage_passes[position] = (
                stage, int(passes or 0))
    for cid, (baseline, policies) in (paired or {}).items():
        if agg.spans[cid].done <= PAIRED_MAX_TRIALS:
            _fold_pairs(session, cid, baseline, policies, agg)
        else:
            agg.paired_skipped.add(cid)
    return agg


MAX_RING = 10  # RingsScore.max is at most 10: the histogram is one SUM per possible score


def main_query(campaign_ids: list[int]):
    """One row per (campaign, cell, policy, status), by conditional aggregation.

    The GROUP BY columns are a prefix that an index on trials (campaign_id, task, condition,
    level, policy, status, outcome_id) serves in order: with it SQLite aggregates while it
    scans instead of sorting every trial (measured 1.6 s vs 3.9 s at 1M trials). Bindings
    and operators come as min/max per group; `_fold_distinct` asks when a group mixes more.
    """
    t, o = m.Trial, m.Outcome
    keys = (t.campaign_id, t.task, t.condition, t.level, t.policy, t.status)
    hist = [func.sum(case((o.score == v, 1), else_=0)) for v in range(MAX_RING + 1)]
    return (select(*keys, func.count(), func.sum(case((o.success, 1), else_=0)), *hist,
                   func.min(t.binding), func.max(t.binding), func.min(o.operator),
                   func.max(o.operator), func.min(o.started_at), func.max(o.ended_at))
            .select_from(t).outerjoin(o, o.id == t.outcome_id)
            .where(t.campaign_id.in_(campaign_ids)).group_by(*keys))


def _fold_main(session: Session, campaign_ids: list[int], agg: Aggregates) -> None:
    mixed_bindings, mixed_operators = False, False
    for row in session.execute(main_query(campaign_ids)):
        cid, task, cond, level, policy, status, count, successes = row[:8]
        b_min, b_max, op_min, op_max, first, last = row[9 + MAX_RING:]
        cell = agg.cell((cid, task, cond, level, policy))
        span = agg.spans[cid]
        cell.bindings.update(b for b in (b_min, b_max) if b)
        mixed_bindings |= b_min != b_max
        if status == m.PENDING:
            cell.pending += count
            span.pending += count
            continue
        if status == m.INVALID:
            cell.invalid += count
            span.invalid += count
            continue
        cell.n += count
        span.done += count
        cell.successes += int(successes or 0)
        for score, k in enumerate(row[8:9 + MAX_RING]):
            if k:
                cell.ring_hist[score] = cell.ring_hist.get(score, 0) + int(k)
        span.operators.update(x for x in (op_min, op_max) if x)
        mixed_operators |= op_min != op_max
        span.first = _min(span.first, first)
        span.last = _max(span.last, last)
    if mixed_bindings or mixed_operators:
        _fold_distinct(session, campaign_ids, agg, mixed_bindings, mixed_operators)


def _fold_distinct(session: Session, campaign_ids: list[int], agg: Aggregates,
                   bindings: bool, operators: bool) -> None:
    """All distinct bindings / operators, needed only when a group held more than two."""
    t, o = m.Trial, m.Outcome
    if bindings:
        q = (select(t.campaign_id, t.task, t.condition, t.level, t.policy, t.binding).distinct()
             .where(t.campaign_id.in_(campaign_ids), t.binding.is_not(None)))
        for cid, task, cond, level, policy, binding in session.execute(q):
            agg.cell((cid, task, cond, level, policy)).bindings.add(binding)
    if operators:
        q = (select(t.campaign_id, o.operator).distinct().select_from(t)
             .join(o, o.id == t.outcome_id)
             .where(t.campaign_id.in_(campaign_ids), t.status == m.DONE))
        for cid, operator in session.execute(q):
            agg.spans[cid].operators.add(operator)


def stages_query(campaign_ids: list[int]):
    t, o, s = m.Trial, m.Outcome, m.OutcomeStage
    keys = (t.campaign_id, t.task, t.condition, t.level, t.policy, s.position, s.stage)
    return (select(*keys, func.sum(cast(s.passed, Integer)))
            .select_from(s).join(o, o.id == s.outcome_id)
            .join(t, and_(t.id == o.trial_id, t.outcome_id == o.id))
            # `+ 0` and `|| ''` keep SQLite from driving the join from the trials index
            # (every trial) instead of from outcome_stages (only staged outcomes)
            .where((t.campaign_id + 0).in_(campaign_ids), t.status.concat("") == m.DONE)
            .group_by(*keys))


def _separate_connections(engine) -> bool:
    """An in-memory SQLite database exists once per connection: it cannot be shared."""
    url = engine.url
    return not (url.get_backend_name() == "sqlite" and url.database in (None, "", ":memory:"))


def _stage_rows(engine, campaign_ids: list[int]) -> list[tuple]:
    """The stage GROUP BY on its own connection, run while the main query scans (sqlite3
    releases the GIL; WAL lets readers share the file). Each SELECT sees its own snapshot
    either way: the pysqlite driver opens no transaction for reads."""
    with engine.connect() as conn:
        return list(conn.execute(stages_query(campaign_ids)))


def pairs_query(campaign_id: int, baseline: str, policy: str):
    """Per cell: concordance counts over initial conditions that both policies ran once.

    A GROUP BY per (cell, initial condition) then per cell, not a self-join (which SQLite
    would run as a nested loop without an index on the pairing columns)."""
    t, o = m.Trial, m.Outcome
    is_b, is_p = t.policy == baseline, t.policy == policy
    inner = (select(t.task, t.condition, t.level,
                    func.max(case((is_b, cast(o.success, Integer)))).label("b"),
                    func.max(case((is_p, cast(o.success, Integer)))).label("p"),
                    func.sum(case((is_b, 1), else_=0)).label("nb"),
                    func.sum(case((is_p, 1), else_=0)).label("np"))
             .select_from(t).join(o, o.id == t.outcome_id)
             .where(t.campaign_id == campaign_id, t.status == m.DONE, t.policy.in_([baseline, policy]),
                    o.success.is_not(None))
             .group_by(t.task, t.condition, t.level, t.initial_index).subquery())
    one = and_(inner.c.nb == 1, inner.c.np == 1)

    def count(p: int, b: int):
        return func.sum(case((and_(one, inner.c.p == p, inner.c.b == b), 1), else_=0))

    ambiguous = func.sum(case((or_(inner.c.nb > 1, inner.c.np > 1), 1), else_=0))
    return (select(inner.c.task, inner.c.condition, inner.c.level, count(1, 1), count(1, 0),
                   count(0, 1), count(0, 0), ambiguous)
            .group_by(inner.c.task, inner.c.condition, inner.c.level))


def _fold_pairs(session: Session, campaign_id: int, baseline: str, policies: list[str],
                agg: Aggregates) -> None:
    """Only cells where every initial condition ran at most once per policy are paired:
    with repeats the pairing would be ambiguous."""
    for policy in policies:
        for task, cond, level, n11, n10, n01, n00, ambiguous in session.execute(
                pairs_query(campaign_id, baseline, policy)):
            if not ambiguous:
                agg.pairs[(campaign_id, task, cond, level, policy, baseline)] = (
                    int(n11), int(n10), int(n01), int(n00))


def artifacts(session: Session, campaign_ids: list[int], limit: int = 500) -> list[dict]:
    """Trials with a stored video or log, for the HTML report's links."""
    t = m.Trial
    q = (select(t.campaign_id, t.id, t.task, t.condition, t.level, t.policy, t.status,
                t.artifact)
         .where(t.campaign_id.in_(campaign_ids), t.artifact.is_not(None))
         .order_by(t.campaign_id, t.seq).limit(limit))
    cols = ("campaign", "trial", "task", "condition", "level", "policy", "status", "artifact")
    return [dict(zip(cols, row)) for row in session.execute(q)]


def _min(a: datetime | None, b: datetime | None) -> datetime | None:
    return b if a is None else a if b is None else min(a, b)


def _max(a: datetime | None, b: datetime | None) -> datetime | None:
    return b if a is None else a if b is None else max(a, b)


def by_campaign(agg: Aggregates) -> dict[int, dict[tuple, CellCounts]]:
    """Cell counts of each campaign keyed by (task, condition, level, policy)."""
    out: dict[int, dict[tuple, CellCounts]] = defaultdict(dict)
    for (cid, task, cond, level, policy), cell in agg.cells.items():
        out[cid][(task, cond, level, policy)] = cell
    return out
