"""Per-cell rows of a table: the value and interval each (cell, policy) shows (Wilson for
binary and per-stage rates, a bootstrap or large-sample interval for ring scores, a published
mean where no per-trial scores exist), and the descriptive views built from those rows and
counts (the paper-style Average, the ring score distributions). No tests here: comparisons
between policies live in `report.tables.comparisons`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from evo0_eval import stats
from evo0_eval.protocol.schema import CellKey
from evo0_eval.report.model_descriptive import AverageRow, Distribution
from evo0_eval.report.model_layout import Column, TableInfo
from evo0_eval.report.model_rows import CellRow
from evo0_eval.report.tables.streams import Streams
from evo0_eval.stats import rings_large
from evo0_eval.store.reads.counts import CellCounts

MEAN_ONLY = "published mean only (no per-trial scores)"


def cell_rows(info: TableInfo, counts: dict[tuple, CellCounts], streams: Streams) -> list[CellRow]:
    """One row per (column, policy, metric) of the table, empty cells included."""
    rows = []
    for col in info.columns:
        for policy in info.policies:
            cc = counts.get((*col.key, policy)) or CellCounts(0, *col.key, policy)
            rows.extend(_cell_rows(info, col, policy, cc, streams))
    return rows


def _cell_rows(
    info: TableInfo, col: Column, policy: str, cc: CellCounts, streams: Streams
) -> list[CellRow]:
    base: dict[str, Any] = dict(
        table=info.name,
        task=col.task,
        condition=col.condition,
        level=col.level,
        policy=policy,
        label=info.labels.get(policy, policy),
        n=cc.n,
        invalid=cc.invalid,
        pending=cc.pending,
    )
    note = "no scored trials" if cc.n == 0 else ""
    if note == "" and cc.n < stats.MIN_N:
        note = f"too few trials for a test (n<{stats.MIN_N})"
    if col.ordinal and cc.published_mean is not None and not cc.ring_hist:
        return [
            CellRow(
                **base,
                metric="score",
                k=None,
                value=cc.published_mean,
                ci_low=None,
                ci_high=None,
                percent_of_max=100 * cc.published_mean / (col.max_score or 1),
                max_score=col.max_score,
                note=MEAN_ONLY,
            )
        ]
    if col.ordinal:
        mean, low, high = _ring_mean(cc.ring_hist, streams.rng("mean", *col.key, policy))
        if len(cc.ring_hist) == 1 and cc.n > 1:
            note = (note + "; " if note else "") + f"all trials scored {next(iter(cc.ring_hist))}"
        pct = 100 * mean / col.max_score if col.max_score and math.isfinite(mean) else None
        return [
            CellRow(
                **base,
                metric="score",
                k=None,
                value=finite(mean),
                ci_low=finite(low),
                ci_high=finite(high),
                percent_of_max=pct,
                max_score=col.max_score,
                note=note,
            )
        ]
    if col.per_stage:
        passes = [cc.stage_passes.get(i, (name, 0))[1] for i, name in enumerate(col.metrics)]
        passes[-1] = cc.successes  # overall success is the last stage, by definition
        return [_binary_row(base, name, k, cc.n, note) for name, k in zip(col.metrics, passes)]
    return [_binary_row(base, "success", cc.successes, cc.n, note)]


def _binary_row(base: dict, metric: str, k: int, n: int, note: str) -> CellRow:
    low, high = stats.wilson(k, n)
    return CellRow(
        **base,
        metric=metric,
        k=k,
        value=k / n if n else None,
        ci_low=finite(low),
        ci_high=finite(high),
        note=note,
    )


def _ring_mean(hist: Mapping[int, int], rng: Any) -> tuple[float, float, float]:
    n = sum(hist.values())
    if n > rings_large.BOOTSTRAP_MAX_N:
        return rings_large.mean_ci(hist)
    return stats.ring_mean_ci(expand_hist(hist), rng=rng)


def expand_hist(hist: Mapping[int, int]) -> list[int]:
    return [s for s in sorted(hist) for _ in range(hist[s])]


def average_rows(info: TableInfo, cells: list[CellRow]) -> list[AverageRow]:
    """Paper-style Average: mean over tasks of the rate (rings as fraction of max)."""
    out = []
    for policy in info.policies:
        values, trials = [], 0
        for col in info.columns:
            row = next(
                c
                for c in cells
                if CellKey.of(c) == col.key
                and c.policy == policy
                and c.metric == col.primary_metric
            )
            trials += row.n
            if row.value is not None:
                # an ordinal row with a value has its percent of the maximum
                values.append(row.percent_of_max / 100 if col.ordinal else row.value)  # type: ignore[operator]
        value = sum(values) / len(values) if values and len(values) == len(info.columns) else None
        out.append(
            AverageRow(
                table=info.name, policy=policy, value=value, tasks=len(info.columns), trials=trials
            )
        )
    return out


def distribution_rows(info: TableInfo, counts: dict[tuple, CellCounts]) -> list[Distribution]:
    out = []
    for col in info.columns:
        if not col.ordinal:
            continue
        for policy in info.policies:
            cc = counts.get((*col.key, policy))
            hist = cc.ring_hist if cc else {}
            out.append(
                Distribution(
                    table=info.name,
                    task=col.task,
                    condition=col.condition,
                    level=col.level,
                    policy=policy,
                    counts=tuple(sorted(hist.items())),
                    max_score=col.max_score or 0,
                )
            )
    return out


def finite(x: float | None) -> float | None:
    """`x` as a float, or None where it is missing or not finite (JSON has no NaN)."""
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else float(x)
