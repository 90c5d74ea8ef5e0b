"""Counts + table layout -> a `Report`: intervals per cell, comparisons vs the baseline with
Holm within each table, one pooled stratified test per table, the descriptive Average.

Every number comes from `report.stats` (scipy, statsmodels). The Holm family of a
table is every comparison in it that has a p-value (binary, staged and ring cells alike);
`TableInfo.holm_family` names them, because whether a claim survives depends on the family.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

from evo0_eval.protocol.schema import CellKey
from evo0_eval.report import stats
from evo0_eval.report.model import (
    AverageRow, CellRow, Column, ComparisonRow, Distribution, PooledRow, Report, TableInfo,
)
from evo0_eval.report.stats import rings_large
from evo0_eval.store.counts import CellCounts

DOUBLE_PREFIX = "scripted:"
MEAN_ONLY = "published mean only (no per-trial scores)"


@dataclass
class Part:
    """One table's inputs: its layout and counts keyed by (task, condition, level, policy)."""

    info: TableInfo
    counts: dict[tuple, CellCounts]
    pairs: dict[tuple, tuple[int, int, int, int]] = field(default_factory=dict)
    paired_skipped: bool = False
    blocks: list[tuple] | None = None  # per-initial-condition outcomes: all-pairs asked for
    sweeps: tuple = ()  # the protocol's `sweeps:` (protocol.sweeps.Sweep)


def policy_labels(policies: tuple[str, ...], counts: dict[tuple, CellCounts]) -> dict[str, str]:
    """`pi0 ← scripted:noisy` for policies bound to a test double, so no table passes a
    double off as the real model (the query string of the URI is left to provenance)."""
    bound: dict[str, set[str]] = {p: set() for p in policies}
    for (_t, _c, _l, policy), cell in counts.items():
        bound.setdefault(policy, set()).update(b for b in cell.bindings if b.startswith(DOUBLE_PREFIX))
    return {p: (f"{p} ← {', '.join(sorted({b.split('?')[0] for b in bound[p]}))}"
                if bound.get(p) else p) for p in policies}


def build_report(parts: list[Part], *, rng: Any) -> Report:
    report = Report()
    for part in parts:
        info = replace(part.info, labels=policy_labels(part.info.policies, part.counts))
        cells = _cells(info, part.counts, rng)
        comps = _comparisons(info, part, cells, rng)
        adjusted = stats.holm([c.p_value for c in comps])
        comps = [replace(c, p_adjusted=p) for c, p in zip(comps, adjusted)]
        family = tuple(_cid(c) for c in comps if c.p_value is not None)
        totals = [sum(getattr(c, a) for c in part.counts.values())
                  for a in ("n", "invalid", "pending")]
        info = replace(info, holm_family=family, done=totals[0], invalid=totals[1],
                       pending=totals[2])
        report.tables.append(info)
        report.cells.extend(cells)
        report.comparisons.extend(comps)
        report.pooled.extend(_pooled(info, cells))
        if info.kind == "tasks":
            report.averages.extend(_averages(info, cells))
        report.distributions.extend(_distributions(info, part.counts))
        _multi(report, info, part, cells, rng)
        if part.paired_skipped:
            report.notes.append(f"{info.name}: paired McNemar tests skipped (campaign too large "
                                "for the pairing join)")
    return report


def _multi(report: Report, info: TableInfo, part: Part, cells: list[CellRow], rng: Any) -> None:
    """All-pairs comparisons and ranking, and sweep trends, when the protocol asks."""
    from evo0_eval.report.tables.allpairs import all_pairs
    from evo0_eval.report.tables.sweep import sweep_rows

    if part.blocks is not None:
        ranking, pairwise, notes = all_pairs(info, part.blocks, rng=rng)
        report.ranking.extend(ranking)
        report.pairwise.extend(pairwise)
        report.notes.extend(notes)
    if part.sweeps:
        report.sweeps.extend(sweep_rows(info, cells, list(part.sweeps)))


def _cid(c: ComparisonRow) -> str:
    level = c.level if c.level != c.condition else None
    where = "/".join(x for x in (c.task, c.condition, level) if x)
    return f"{where}:{c.metric}:{c.policy} vs {c.baseline}"


def _cells(info: TableInfo, counts: dict[tuple, CellCounts], rng: Any) -> list[CellRow]:
    rows = []
    for col in info.columns:
        for policy in info.policies:
            cc = counts.get((*col.key, policy)) or CellCounts(0, *col.key, policy)
            rows.extend(_cell_rows(info, col, policy, cc, rng))
    return rows


def _cell_rows(info: TableInfo, col: Column, policy: str, cc: CellCounts,
               rng: Any) -> list[CellRow]:
    base = dict(table=info.name, task=col.task, condition=col.condition, level=col.level,
                policy=policy, label=info.labels.get(policy, policy), n=cc.n,
                invalid=cc.invalid, pending=cc.pending)
    note = "no scored trials" if cc.n == 0 else ""
    if note == "" and cc.n < stats.MIN_N:
        note = f"too few trials for a test (n<{stats.MIN_N})"
    if col.ordinal and cc.published_mean is not None and not cc.ring_hist:
        return [CellRow(**base, metric="score", k=None, value=cc.published_mean, ci_low=None,
                        ci_high=None, percent_of_max=100 * cc.published_mean / (col.max_score or 1),
                        max_score=col.max_score, note=MEAN_ONLY)]
    if col.ordinal:
        mean, low, high = _ring_mean(cc.ring_hist, rng)
        pct = 100 * mean / col.max_score if col.max_score and math.isfinite(mean) else None
        return [CellRow(**base, metric="score", k=None, value=_f(mean), ci_low=_f(low),
                        ci_high=_f(high), percent_of_max=pct, max_score=col.max_score,
                        note=note)]
    if col.per_stage:
        passes = [cc.stage_passes.get(i, (name, 0))[1] for i, name in enumerate(col.metrics)]
        passes[-1] = cc.successes  # overall success is the last stage, by definition
        return [_binary_row(base, name, k, cc.n, note) for name, k in zip(col.metrics, passes)]
    return [_binary_row(base, "success", cc.successes, cc.n, note)]


def _binary_row(base: dict, metric: str, k: int, n: int, note: str) -> CellRow:
    low, high = stats.wilson(k, n)
    return CellRow(**base, metric=metric, k=k, value=k / n if n else None, ci_low=_f(low),
                   ci_high=_f(high), note=note)


def _ring_mean(hist: dict[int, int], rng: Any) -> tuple[float, float, float]:
    n = sum(hist.values())
    if n > rings_large.BOOTSTRAP_MAX_N:
        return rings_large.mean_ci(hist)
    return stats.ring_mean_ci(_expand(hist), rng=rng)


def _expand(hist: dict[int, int]) -> list[int]:
    return [s for s in sorted(hist) for _ in range(hist[s])]


def _comparisons(info: TableInfo, part: Part, cells: list[CellRow],
                 rng: Any) -> list[ComparisonRow]:
    index = {(CellKey.of(c), c.policy, c.metric): c for c in cells}
    out = []
    for col in info.columns:
        metric = col.primary_metric
        base_cell = index[(col.key, info.baseline, metric)]
        for policy in info.policies[1:]:
            cell = index[(col.key, policy, metric)]
            if col.ordinal:
                out.append(_ring_comparison(info, col, policy, part.counts, rng))
            else:
                pair = part.pairs.get((*col.key, policy, info.baseline))
                out.append(_binary_comparison(info, col, metric, cell, base_cell, pair))
    return out


def _binary_comparison(info: TableInfo, col: Column, metric: str, cell: CellRow,
                       base: CellRow, pair: tuple | None) -> ComparisonRow:
    k1, n1, k0, n0 = cell.k or 0, cell.n, base.k or 0, base.n
    res = stats.compare_binary(k1, n1, k0, n0)
    prob = stats.posterior_prob_better(k1, n1, k0, n0) if n1 and n0 else None
    paired_p = paired_n = None
    if pair is not None:
        n11, n10, n01, n00 = pair
        pairs = [(True, True)] * n11 + [(True, False)] * n10 + [(False, True)] * n01 + [
            (False, False)] * n00
        paired_p, paired_n = stats.mcnemar_exact(pairs), len(pairs)
    return ComparisonRow(
        table=info.name, task=col.task, condition=col.condition, level=col.level,
        metric=metric, policy=cell.policy, baseline=info.baseline, diff=_f(res.diff),
        diff_ci_low=_f(res.diff_ci_low), diff_ci_high=_f(res.diff_ci_high),
        p_value=res.p_value, p_adjusted=None, test=res.test, prob_better=prob,
        paired_p=paired_p, paired_n=paired_n if paired_p is not None else None)


def _ring_comparison(info: TableInfo, col: Column, policy: str, counts: dict,
                     rng: Any) -> ComparisonRow:
    c1 = counts.get((*col.key, policy)) or CellCounts(0, *col.key, policy)
    c0 = counts.get((*col.key, info.baseline)) or CellCounts(0, *col.key, info.baseline)
    h1, h0 = c1.ring_hist, c0.ring_hist
    if not (h1 or h0) and c1.published_mean is not None and c0.published_mean is not None:
        res = stats.Comparison(c1.published_mean - c0.published_mean, math.nan, math.nan,
                                   None, "no test: " + MEAN_ONLY)
    elif h1 and h0 and max(c1.n, c0.n) > rings_large.BOOTSTRAP_MAX_N:
        res = rings_large.compare(h1, h0)
    else:
        res = stats.compare_rings(_expand(h1), _expand(h0), rng=rng)
    return ComparisonRow(
        table=info.name, task=col.task, condition=col.condition, level=col.level,
        metric="score", policy=policy, baseline=info.baseline, diff=_f(res.diff),
        diff_ci_low=_f(res.diff_ci_low), diff_ci_high=_f(res.diff_ci_high),
        p_value=res.p_value, p_adjusted=None, test=res.test)


def _pooled(info: TableInfo, cells: list[CellRow]) -> list[PooledRow]:
    """The primary endpoint: one stratified test per compared policy over the table's binary
    cells (staged cells by overall success); ring scores never join it."""
    index = {(CellKey.of(c), c.policy, c.metric): c for c in cells}
    out = []
    for policy in info.policies[1:]:
        strata = []
        for col in info.columns:
            if col.ordinal:
                continue
            a = index[(col.key, policy, col.primary_metric)]
            b = index[(col.key, info.baseline, col.primary_metric)]
            strata.append((a.k or 0, a.n, b.k or 0, b.n))
        if not strata:
            continue
        res = stats.pooled_stratified(strata)
        out.append(PooledRow(table=info.name, policy=policy, baseline=info.baseline,
                             p_value=res.p_value, test=res.test, odds_ratio=res.odds_ratio,
                             strata=len(strata)))
    return out


def _averages(info: TableInfo, cells: list[CellRow]) -> list[AverageRow]:
    """Paper-style Average: mean over tasks of the rate (rings as fraction of max)."""
    out = []
    for policy in info.policies:
        values, trials = [], 0
        for col in info.columns:
            row = next(c for c in cells if CellKey.of(c) == col.key
                       and c.policy == policy and c.metric == col.primary_metric)
            trials += row.n
            if row.value is not None:
                values.append(row.percent_of_max / 100 if col.ordinal else row.value)
        value = sum(values) / len(values) if values and len(values) == len(info.columns) else None
        out.append(AverageRow(table=info.name, policy=policy, value=value,
                              tasks=len(info.columns), trials=trials))
    return out


def _distributions(info: TableInfo, counts: dict[tuple, CellCounts]) -> list[Distribution]:
    out = []
    for col in info.columns:
        if not col.ordinal:
            continue
        for policy in info.policies:
            cc = counts.get((*col.key, policy))
            hist = cc.ring_hist if cc else {}
            out.append(Distribution(
                table=info.name, task=col.task, condition=col.condition, level=col.level,
                policy=policy, counts=tuple(sorted(hist.items())), max_score=col.max_score or 0))
    return out


def _f(x: float | None) -> float | None:
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else float(x)
