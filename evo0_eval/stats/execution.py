"""Execution metrics of rollouts: per-trial latency quantiles and per-cell summaries.

A trial's record (router or sim) carries its rollout duration, its policy calls and the p50
and p95 of its per-call latency; a cell's row summarises its trials. Latency is summarised
per trial first, then across trials (the median of the trials' p50s and of their p95s),
because the router stores each trial's quantiles, not every call, and because a cell's
trials are the unit the report counts: one trial with a thousand slow calls is one slow
trial, not a thousand. Quantiles are numpy's default (linear interpolation between order
statistics, Hyndman & Fan 1996 type 7).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


def quantiles(values: Sequence[float], qs: Sequence[float] = (50.0, 95.0)) -> tuple[float, ...]:
    """The `qs` percentiles of `values` (type 7); empty input is an error of the caller."""
    if not values:
        raise ValueError("quantiles of no values")
    return tuple(float(x) for x in np.percentile(np.asarray(values, dtype=float), list(qs)))


def latency_record(latencies_ms: Sequence[float]) -> dict[str, float | int]:
    """`policy_calls` and, with at least one call, `latency_p50_ms` / `latency_p95_ms`."""
    out: dict[str, float | int] = {"policy_calls": len(latencies_ms)}
    if latencies_ms:
        p50, p95 = quantiles(latencies_ms)
        out.update(latency_p50_ms=round(p50, 3), latency_p95_ms=round(p95, 3))
    return out


@dataclass(frozen=True)
class TrialExecution:
    """One trial's metrics; None where its face did not measure one."""

    duration_s: float | None = None
    policy_calls: int | None = None
    p50_ms: float | None = None
    p95_ms: float | None = None
    clamps: int | None = None


@dataclass(frozen=True)
class ExecutionSummary:
    """A cell's trials: how many have a record, duration median and quartiles, calls,
    the medians over trials of their latency p50 and p95, and clamps."""

    trials: int
    duration_median_s: float | None
    duration_q1_s: float | None
    duration_q3_s: float | None
    calls_median: float | None
    calls_total: int | None
    p50_median_ms: float | None
    p95_median_ms: float | None
    clamps_total: int | None
    clamped_trials: int | None


def _median(values: list[float]) -> float | None:
    return float(np.median(values)) if values else None


def summarize(records: Sequence[TrialExecution]) -> ExecutionSummary:
    """One cell's summary; a metric no trial measured stays None (not 0)."""
    durations = [r.duration_s for r in records if r.duration_s is not None]
    calls = [r.policy_calls for r in records if r.policy_calls is not None]
    p50s = [r.p50_ms for r in records if r.p50_ms is not None]
    p95s = [r.p95_ms for r in records if r.p95_ms is not None]
    clamps = [r.clamps for r in records if r.clamps is not None]
    q1 = q3 = None
    if durations:
        q1, q3 = quantiles(durations, (25.0, 75.0))
    return ExecutionSummary(
        trials=len(records),
        duration_median_s=_median([float(d) for d in durations]),
        duration_q1_s=q1,
        duration_q3_s=q3,
        calls_median=_median([float(c) for c in calls]),
        calls_total=sum(calls) if calls else None,
        p50_median_ms=_median(p50s),
        p95_median_ms=_median(p95s),
        clamps_total=sum(clamps) if clamps else None,
        clamped_trials=sum(1 for c in clamps if c > 0) if clamps else None,
    )
