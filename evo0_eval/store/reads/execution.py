"""Per-trial execution metrics — rollout duration, policy calls, latency p50/p95, clamps —
from where each face stores them, merged into one record per trial:

- the router's latest `route` event of the trial (calls, p50_ms, p95_ms and `duration_s`,
  first call to latest reply; router.stats),
- the outcome's `extra` otherwise (a sim trial's policy loop, backends.sim.execution; an
  operator trial without the router has only its timed `duration_s`),
- the clamp count from the safety limits' latest `safety` event of the trial, where the
  router enforces a `safety:` block (store.writes.safety_events: its `clamped` chunks).

One function per use: `with_metrics` adds the columns to `export`'s rows in chunks,
`cell_metrics` gives the report each cell's done trials.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

from sqlalchemy import select
from sqlalchemy.orm import Session

from evo0_eval.stats.execution import TrialExecution
from evo0_eval.store.schema import models as m
from evo0_eval.store.writes.safety_events import COUNTS as SAFETY

METRIC_COLUMNS = ("duration_s", "policy_calls", "latency_p50_ms", "latency_p95_ms", "clamps")
ROUTE = "route"  # the router's event kind (rollouts.record_route)
CHUNK = 5_000  # trial ids per IN list


def _number(value) -> float | None:
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    return float(value)


def _count(value) -> int | None:
    number = _number(value)
    return None if number is None else int(number)


def merged(route: dict | None, extra: dict | None, safety: dict | None) -> TrialExecution:
    """One trial's metrics: the router's record where it routed calls, else the outcome's."""
    if route and route.get("calls"):
        duration, calls = route.get("duration_s"), route.get("calls")
        p50, p95 = route.get("p50_ms"), route.get("p95_ms")
    else:
        extra = extra or {}
        duration, calls = extra.get("duration_s"), extra.get("policy_calls")
        p50, p95 = extra.get("latency_p50_ms"), extra.get("latency_p95_ms")
    if safety:
        clamps = _count(safety.get("clamped"))
    else:  # an imported trial carries the export's count in its outcome
        clamps = _count((extra or {}).get("clamps"))
    return TrialExecution(_number(duration), _count(calls), _number(p50), _number(p95), clamps)


def as_columns(rec: TrialExecution) -> dict:
    return dict(
        zip(METRIC_COLUMNS, (rec.duration_s, rec.policy_calls, rec.p50_ms, rec.p95_ms, rec.clamps))
    )


def _latest(session: Session, kind: str, ids: list[int]) -> dict[int, dict]:
    rows = session.execute(
        select(m.Event.trial_id, m.Event.payload)
        .where(m.Event.trial_id.in_(ids), m.Event.kind == kind)
        .order_by(m.Event.id)
    ).all()
    return {tid: dict(p or {}) for tid, p in rows if tid is not None}


def trial_metrics(session: Session, trial_ids: list[int]) -> dict[int, TrialExecution]:
    """The merged record of each trial (its current outcome's extra, if any)."""
    out: dict[int, TrialExecution] = {}
    for start in range(0, len(trial_ids), CHUNK):
        ids = trial_ids[start : start + CHUNK]
        routes, safety = _latest(session, ROUTE, ids), _latest(session, SAFETY, ids)
        extras = dict(
            session.execute(
                select(m.Trial.id, m.Outcome.extra)
                .join(m.Outcome, m.Outcome.id == m.Trial.outcome_id)
                .where(m.Trial.id.in_(ids))
            ).all()
        )
        for tid in ids:
            out[tid] = merged(routes.get(tid), extras.get(tid), safety.get(tid))
    return out


def with_metrics(session: Session, rows: Iterable[dict]) -> Iterator[dict]:
    """`export`'s rows (store.reads.trial_table) with METRIC_COLUMNS added, a chunk at a
    time so a million-trial export stays streamed."""
    it = iter(rows)
    while chunk := list(itertools.islice(it, CHUNK)):
        metrics = trial_metrics(session, [row["trial"] for row in chunk])
        for row in chunk:
            yield {**row, **as_columns(metrics[row["trial"]])}


@dataclass(frozen=True)
class CellMetrics:
    """One campaign cell and policy's done trials' records (for the report's duration table)."""

    campaign_id: int
    task: str
    condition: str | None
    level: str | None
    policy: str
    trials: tuple[TrialExecution, ...]


def cell_metrics(session: Session, campaign_ids: list[int]) -> list[CellMetrics]:
    """Per campaign, cell and policy, the records of its done (scored) trials: the trials
    its success column counts. Cells with no measured metric are left out."""
    t = m.Trial
    rows = session.execute(
        select(t.id, t.campaign_id, t.task, t.condition, t.level, t.policy)
        .where(t.campaign_id.in_(campaign_ids), t.status == m.DONE)
        .order_by(t.campaign_id, t.seq)
    ).all()
    metrics = trial_metrics(session, [r[0] for r in rows])
    cells: dict[tuple[int, str, str | None, str | None, str], list[TrialExecution]] = {}
    for tid, cid, task, condition, level, policy in rows:
        cells.setdefault((cid, task, condition, level, policy), []).append(metrics[tid])
    return [
        CellMetrics(cid, task, condition, level, policy, tuple(recs))
        for (cid, task, condition, level, policy), recs in cells.items()
        if any(r != TrialExecution() for r in recs)
    ]
