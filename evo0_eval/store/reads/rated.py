"""A campaign's report counts with a second rater's scores in place of the operator's, for
a protocol whose `analysis.primary_rater` names that rater.

Only the rater's own reviews count: a done trial the rater has not reviewed is left out of
every count (as a skipped trial is: neither scored nor owed) and listed in `Coverage`, so
the report says how many were left out; the operator's score never stands in for a
missing review. Invalid and pending trials count as they do for the operator. Failure tags
are the operator's and are not counted here. One row per trial is read (a review is typed
by a person, so a campaign holds hundreds, not millions)."""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import and_, select
from sqlalchemy.orm import Session

from evo0_eval.store.reads.counts import (
    Aggregates,
    CampaignSpan,
    CellTally,
    Key,
    Pairs,
    frozen_map,
)
from evo0_eval.store.reads.review_rows import Coverage
from evo0_eval.store.schema import models as m

LISTED = 20  # unreviewed trial ids named in the report's note


def _rows(session: Session, campaign_id: int, rater: str):
    t, r = m.Trial, m.Review
    return session.execute(
        select(
            t.id,
            t.task,
            t.condition,
            t.level,
            t.policy,
            t.status,
            t.initial_index,
            t.binding,
            t.started_at,
            t.ended_at,
            r.id,
            r.success,
            r.score,
            r.stages,
        )
        .outerjoin(r, and_(r.trial_id == t.id, r.rater == rater))
        .where(t.campaign_id == campaign_id)
        .order_by(t.seq)
    ).all()


@dataclass
class _Span:
    done: int = 0
    invalid: int = 0
    pending: int = 0
    first: datetime | None = None
    last: datetime | None = None

    def saw(self, start: datetime | None, end: datetime | None) -> None:
        self.done += 1
        self.first = min((t for t in (self.first, start) if t is not None), default=None)
        self.last = max((t for t in (self.last, end) if t is not None), default=None)


def rated_aggregate(
    session: Session,
    campaign_id: int,
    rater: str,
    *,
    stages: bool = True,
    paired: Mapping[int, tuple[str, list[str]] | list[tuple[str, str]]] | None = None,
) -> tuple[Aggregates, Coverage]:
    """`report_counts.aggregate` for one campaign over the rater's scores (see the module)."""
    cells: dict[Key, CellTally] = {}
    span = _Span()
    scored: list[tuple] = []  # (cell, initial, policy, success) of reviewed trials
    unreviewed: list[int] = []
    done = 0
    for row in _rows(session, campaign_id, rater):
        tid, task, cond, level, policy, status, ic, binding, start, end, rid, ok, score, st = row
        key: Key = (campaign_id, task, cond, level, policy)
        cell = cells.setdefault(key, CellTally())
        if binding:
            cell.bindings.add(binding)
        if status in (m.PENDING, m.INVALID):
            setattr(cell, status, getattr(cell, status) + 1)
            setattr(span, status, getattr(span, status) + 1)
            continue
        if status != m.DONE:
            continue
        done += 1
        if rid is None:
            unreviewed.append(tid)
            continue
        _count(cell, ok, score, st if stages else None)
        span.saw(start, end)
        if ok is not None:
            scored.append(((task, cond, level), ic, policy, bool(ok)))
    who = frozenset({rater}) if span.done else frozenset()
    spans = {
        campaign_id: CampaignSpan(who, span.first, span.last, span.done, span.invalid, span.pending)
    }
    agg = Aggregates(
        frozen_map({k: c.frozen(k) for k, c in cells.items()}),
        frozen_map(spans),
        frozen_map(_pairs(campaign_id, scored, (paired or {}).get(campaign_id))),
    )
    covered = Coverage(campaign_id, rater, done, done - len(unreviewed), tuple(unreviewed[:LISTED]))
    return agg, covered


def _count(cell: CellTally, ok: bool | None, score: int | None, staged: str | None) -> None:
    cell.n += 1
    if ok:
        cell.successes += 1
    if score is not None:
        cell.ring_hist[score] = cell.ring_hist.get(score, 0) + 1
    for position, (stage, passed) in enumerate(json.loads(staged) if staged else ()):
        _, count = cell.stage_passes.get(position, (stage, 0))
        cell.stage_passes[position] = (stage, count + (1 if passed else 0))


def _pairs(campaign_id: int, scored: list[tuple], spec) -> dict[tuple, Pairs]:
    """The McNemar counts of `report_counts.pairs_query` over the rater's successes: per cell,
    initial conditions both policies ran once; a cell with a repeated one is not paired."""
    if not spec:
        return {}
    pairs = spec if isinstance(spec, list) else [(p, spec[0]) for p in spec[1]]
    out = {}
    for policy, baseline in pairs:
        blocks: dict[tuple, dict[str, list[bool]]] = {}
        for cell, ic, pol, ok in scored:
            if pol in (policy, baseline):
                blocks.setdefault((cell, ic), {}).setdefault(pol, []).append(ok)
        per_cell: dict[tuple, list[int]] = {}
        for (cell, _), by in blocks.items():
            tally = per_cell.setdefault(cell, [0, 0, 0, 0, 0])
            p, b = by.get(policy, []), by.get(baseline, [])
            if len(p) > 1 or len(b) > 1:
                tally[4] += 1
            elif len(p) == len(b) == 1:
                tally[(0 if b[0] else 1) + (0 if p[0] else 2)] += 1
        for cell, tally in per_cell.items():
            if not tally[4]:  # (both, only policy, only baseline, neither)
                both, only_policy, only_baseline, neither = tally[:4]
                out[(campaign_id, *cell, policy, baseline)] = (
                    both,
                    only_policy,
                    only_baseline,
                    neither,
                )
    return out
