"""The report's counts in SQL: one GROUP BY over trials alone (each caches its *current*
outcome, migrations 0006 and 0007) gives, per campaign, cell and policy: scored trials,
successes, invalid and pending trials, the ring-score histogram, stage passes, bindings,
operators and the failure-tag counts; the campaign's time span is two index seeks, and the
paired (McNemar) counts that `regress` and the report share are one more GROUP BY per
compared policy. Python only folds the grouped rows (tens to hundreds), never one row per
trial, so a campaign reports in about the time the database needs to scan it; the answers
are plain frozen counts (`store.reads.counts`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from datetime import datetime

from sqlalchemy import Integer, and_, case, cast, func, or_, select
from sqlalchemy.orm import Session

from evo0_eval.store.reads.counts import (
    Aggregates,
    CampaignSpan,
    CellTally,
    Key,
    frozen_map,
)
from evo0_eval.store.reads.tags import TagFold
from evo0_eval.store.schema import models as m

PAIRED_MAX_TRIALS = 100_000
"""Paired (McNemar) counts cost one more GROUP BY per compared policy; above this many trials
in a campaign they are skipped (the report says so), keeping big reports near one scan."""


@dataclass
class _Span:
    operators: set[str] = field(default_factory=set)
    first: datetime | None = None
    last: datetime | None = None
    done: int = 0
    invalid: int = 0
    pending: int = 0


@dataclass
class _Fold:
    cells: dict[Key, CellTally] = field(default_factory=dict)
    spans: dict[int, _Span] = field(default_factory=dict)
    pairs: dict[tuple, tuple[int, int, int, int]] = field(default_factory=dict)
    paired_skipped: set[int] = field(default_factory=set)
    tags: TagFold = field(default_factory=TagFold)

    def cell(self, key: Key) -> CellTally:
        if key not in self.cells:
            self.cells[key] = CellTally()
        return self.cells[key]

    def freeze(self) -> Aggregates:
        cells = {k: c.frozen(k) for k, c in self.cells.items()}
        spans = {
            cid: CampaignSpan(frozenset(s.operators), s.first, s.last, s.done, s.invalid, s.pending)
            for cid, s in self.spans.items()
        }
        return Aggregates(
            frozen_map(cells),
            frozen_map(spans),
            frozen_map(self.pairs),
            frozenset(self.paired_skipped),
            self.tags.rows(),
        )


def aggregate(
    session: Session,
    campaign_ids: list[int],
    *,
    stages: bool = True,
    paired: Mapping[int, tuple[str, list[str]] | list[tuple[str, str]]] | None = None,
) -> Aggregates:
    """Counts for the campaigns; `paired` maps campaign id -> (baseline, compared policies),
    or a list of (policy, reference) pairs, for the McNemar counts."""
    agg = _Fold(spans={cid: _Span() for cid in campaign_ids})
    if not campaign_ids:
        return agg.freeze()
    _fold_main(session, campaign_ids, agg, stages)
    _fold_spans(session, campaign_ids, agg)
    for cid, spec in (paired or {}).items():
        pairs = spec if isinstance(spec, list) else [(p, spec[0]) for p in spec[1]]
        if agg.spans[cid].done <= PAIRED_MAX_TRIALS:
            _fold_pairs(session, cid, pairs, agg)
        else:
            agg.paired_skipped.add(cid)
    return agg.freeze()


MAX_RING = 10  # RingsScore.max is at most 10: scores outside 0..MAX_RING are no ring score


def main_query(campaign_ids: list[int]):
    """One row per (campaign, cell, policy, status, success, score, binding, operator, tags,
    stages) with its count, from `trials` alone: migrations 0006 and 0007 cache the current
    outcome's success, score, operator, tags and stages on each trial, and `ix_trials_cell` is
    exactly these columns in this order, so SQLite aggregates while it scans the index
    alone (no sort, no table rows, no join to outcomes; at a million trials the join cost as
    much again as the scan). The few hundred grouped rows are folded in Python; grouping
    (not CASE sums per score) keeps the per-trial work to one counter."""
    t = m.Trial
    keys = (
        t.campaign_id,
        t.task,
        t.condition,
        t.level,
        t.policy,
        t.status,
        t.success,
        t.score,
        t.binding,
        t.operator,
        t.tags,
        t.stages,
    )
    return select(*keys, func.count()).where(t.campaign_id.in_(campaign_ids)).group_by(*keys)


def _fold_main(session: Session, campaign_ids: list[int], agg: _Fold, stages: bool) -> None:
    parsed: dict[str, list] = {}  # each distinct stages text is parsed once
    for row in session.execute(main_query(campaign_ids)):
        (
            cid,
            task,
            cond,
            level,
            policy,
            status,
            success,
            score,
            binding,
            operator,
            tags,
            staged,
            count,
        ) = row
        cell = agg.cell((cid, task, cond, level, policy))
        span = agg.spans[cid]
        if binding:
            cell.bindings.add(binding)
        if status == m.PENDING:
            cell.pending += count
            span.pending += count
            continue
        if status == m.INVALID:
            cell.invalid += count
            span.invalid += count
            continue
        if status != m.DONE:  # e.g. skipped by sequential stopping: neither scored nor owed
            continue
        cell.n += count
        span.done += count
        if success:
            cell.successes += count
        if score is not None and 0 <= score <= MAX_RING:
            cell.ring_hist[score] = cell.ring_hist.get(score, 0) + count
        if operator:
            span.operators.add(operator)
        agg.tags.add(cid, policy, success, tags, count)
        if stages and staged:
            if staged not in parsed:
                parsed[staged] = json.loads(staged)
            _add_stages(cell, parsed[staged], count)


def _add_stages(cell: CellTally, results: list, count: int) -> None:
    """`count` done trials whose current outcome had these [stage, passed] results."""
    for position, (stage, passed) in enumerate(results):
        _, passes = cell.stage_passes.get(position, (stage, 0))
        cell.stage_passes[position] = (stage, passes + (count if passed else 0))


def span_query(campaign_ids: list[int]):
    """Per campaign: the first start and the last end of its done trials. Each is a
    correlated min/max over one partial index (`ix_trials_started_at`, `ix_trials_ended_at`,
    migration 0007), which SQLite and PostgreSQL both answer with one index seek, not a scan
    (the times in the main GROUP BY were about half its cost)."""
    t, c = m.Trial, m.Campaign

    def edge(agg, column):
        return (
            select(agg(column))
            .where(t.campaign_id == c.id, t.status == m.DONE, column.is_not(None))
            .scalar_subquery()
        )

    return select(c.id, edge(func.min, t.started_at), edge(func.max, t.ended_at)).where(
        c.id.in_(campaign_ids)
    )


def _fold_spans(session: Session, campaign_ids: list[int], agg: _Fold) -> None:
    for cid, first, last in session.execute(span_query(campaign_ids)):
        agg.spans[cid].first, agg.spans[cid].last = first, last


def pairs_query(campaign_id: int, baseline: str, policy: str):
    """Per cell: concordance counts over initial conditions that both policies ran once.

    A GROUP BY per (cell, initial condition) then per cell, not a self-join (which SQLite
    would run as a nested loop without an index on the pairing columns)."""
    t, o = m.Trial, m.Outcome
    is_b, is_p = t.policy == baseline, t.policy == policy
    inner = (
        select(
            t.task,
            t.condition,
            t.level,
            func.max(case((is_b, cast(o.success, Integer)))).label("b"),
            func.max(case((is_p, cast(o.success, Integer)))).label("p"),
            func.sum(case((is_b, 1), else_=0)).label("nb"),
            func.sum(case((is_p, 1), else_=0)).label("np"),
        )
        .select_from(t)
        .join(o, o.id == t.outcome_id)
        .where(
            t.campaign_id == campaign_id,
            t.status == m.DONE,
            t.policy.in_([baseline, policy]),
            o.success.is_not(None),
        )
        .group_by(t.task, t.condition, t.level, t.initial_index)
        .subquery()
    )
    one = and_(inner.c.nb == 1, inner.c.np == 1)

    def count(p: int, b: int):
        return func.sum(case((and_(one, inner.c.p == p, inner.c.b == b), 1), else_=0))

    ambiguous = func.sum(case((or_(inner.c.nb > 1, inner.c.np > 1), 1), else_=0))
    return select(
        inner.c.task,
        inner.c.condition,
        inner.c.level,
        count(1, 1),
        count(1, 0),
        count(0, 1),
        count(0, 0),
        ambiguous,
    ).group_by(inner.c.task, inner.c.condition, inner.c.level)


def _fold_pairs(
    session: Session, campaign_id: int, pairs: list[tuple[str, str]], agg: _Fold
) -> None:
    """Only cells where every initial condition ran at most once per policy are paired:
    with repeats the pairing would be ambiguous."""
    for policy, baseline in pairs:
        for task, cond, level, n11, n10, n01, n00, ambiguous in session.execute(
            pairs_query(campaign_id, baseline, policy)
        ):
            if not ambiguous:
                agg.pairs[(campaign_id, task, cond, level, policy, baseline)] = (
                    int(n11),
                    int(n10),
                    int(n01),
                    int(n00),
                )
