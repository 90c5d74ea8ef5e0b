"""Comparisons between policies within a table: which (compared, reference) pairs the plan
has (each policy vs the baseline, all pairs when asked, the exploratory `--baseline` view),
one row per pair and metric (binary rates with McNemar on recorded pairs, ring scores by
their mean), and Cochran's Q per binary cell when 3+ policies ran the same initial
conditions. Holm adjustment and roles are applied later by `report.tables.family`.
"""

from __future__ import annotations

import math
from typing import Any

from evo0_eval import stats
from evo0_eval.report.model_layout import Column, TableInfo
from evo0_eval.report.model_rows import CellRow, ComparisonRow
from evo0_eval.report.tables.cells import MEAN_ONLY, expand_hist, finite
from evo0_eval.report.tables.streams import Streams
from evo0_eval.stats import rings_large
from evo0_eval.store.reads.counts import CellCounts


def policy_pairs(info: TableInfo) -> list[tuple[str, str]]:
    """(compared, reference) pairs: each compared policy vs the baseline, and with
    `comparisons: all-pairs` every pair of compared policies too (earlier listed as reference)."""
    pairs = [(p, info.baseline) for p in info.policies[1:]]
    if info.analysis.get("comparisons") == "all-pairs":
        rest = info.policies[1:]
        pairs += [(b, a) for i, a in enumerate(rest) for b in rest[i + 1 :]]
    return pairs + exploratory_pairs(info, pairs)


def exploratory_pairs(info: TableInfo, planned: list[tuple[str, str]]) -> list[tuple[str, str]]:
    """`report --baseline X`: every other policy vs X, where the plan has no such pair."""
    x = info.exploratory_baseline
    if x is None:
        return []
    return [(p, x) for p in info.policies if p != x and (p, x) not in planned]


def comparison_rows(
    info: TableInfo,
    counts: dict[tuple, CellCounts],
    pairs: dict[tuple, tuple[int, int, int, int]],
    cells: list[CellRow],
    streams: Streams,
) -> list[ComparisonRow]:
    """Every planned comparison: each stage of a staged cell (not only the last), ring
    cells by their score, binary cells by success (McNemar where `pairs` has the cell's
    recorded pairs, its primary metric only)."""
    index = {((c.task, c.condition, c.level), c.policy, c.metric): c for c in cells}
    out = []
    for col in info.columns:
        for policy, ref in policy_pairs(info):
            if col.ordinal:
                rng = streams.rng("compare", *col.key, policy, ref)
                out.append(_ring_comparison(info, col, policy, ref, counts, rng))
                continue
            for metric in col.metrics:
                pair = pairs.get((*col.key, policy, ref)) if metric == col.primary_metric else None
                out.append(
                    _binary_comparison(
                        info,
                        col,
                        metric,
                        index[(col.key, policy, metric)],
                        index[(col.key, ref, metric)],
                        pair,
                    )
                )
    return out


def _binary_comparison(
    info: TableInfo, col: Column, metric: str, cell: CellRow, base: CellRow, pair: tuple | None
) -> ComparisonRow:
    k1, n1, k0, n0 = cell.k or 0, cell.n, base.k or 0, base.n
    res = stats.compare_binary(k1, n1, k0, n0)
    # P(better) is unadjusted: shown only where the cell could be tested at all
    prob = stats.posterior_prob_better(k1, n1, k0, n0) if min(n1, n0) >= stats.MIN_N else None
    paired_p = paired_n = None
    paired_ci: tuple[float | None, float | None] = (None, None)
    if pair is not None:
        n11, n10, n01, n00 = pair
        pairs = (
            [(True, True)] * n11
            + [(True, False)] * n10
            + [(False, True)] * n01
            + [(False, False)] * n00
        )
        paired_p, paired_n = stats.mcnemar_exact(pairs), len(pairs)
        if paired_p is not None:
            from evo0_eval.stats.paired import tango_interval

            paired_ci = tango_interval(n10, n01, len(pairs))
    return ComparisonRow(
        table=info.name,
        task=col.task,
        condition=col.condition,
        level=col.level,
        metric=metric,
        policy=cell.policy,
        baseline=base.policy,
        diff=finite(res.diff),
        diff_ci_low=finite(res.diff_ci_low),
        diff_ci_high=finite(res.diff_ci_high),
        p_value=res.p_value,
        p_adjusted=None,
        test=res.test,
        prob_better=prob,
        paired_p=paired_p,
        paired_n=paired_n if paired_p is not None else None,
        paired_ci_low=paired_ci[0],
        paired_ci_high=paired_ci[1],
        k1=k1,
        n1=n1,
        k0=k0,
        n0=n0,
    )


def _ring_comparison(
    info: TableInfo, col: Column, policy: str, ref: str, counts: dict, rng: Any
) -> ComparisonRow:
    c1 = counts.get((*col.key, policy)) or CellCounts(0, *col.key, policy)
    c0 = counts.get((*col.key, ref)) or CellCounts(0, *col.key, ref)
    h1, h0 = c1.ring_hist, c0.ring_hist
    if not (h1 or h0) and c1.published_mean is not None and c0.published_mean is not None:
        res = stats.Comparison(
            c1.published_mean - c0.published_mean, math.nan, math.nan, None, "no test: " + MEAN_ONLY
        )
    elif h1 and h0 and max(c1.n, c0.n) > rings_large.BOOTSTRAP_MAX_N:
        res = rings_large.compare(h1, h0)
    else:
        res = stats.compare_rings(expand_hist(h1), expand_hist(h0), rng=rng)
    return ComparisonRow(
        table=info.name,
        task=col.task,
        condition=col.condition,
        level=col.level,
        metric="score",
        policy=policy,
        baseline=ref,
        diff=finite(res.diff),
        diff_ci_low=finite(res.diff_ci_low),
        diff_ci_high=finite(res.diff_ci_high),
        p_value=res.p_value,
        p_adjusted=None,
        test=res.test,
        n1=c1.n,
        n0=c0.n,
    )


def omnibus_rows(info: TableInfo, patterns: dict[tuple, dict[tuple[int, ...], int]]) -> list[dict]:
    """Cochran's Q per binary cell when 3+ policies ran the same initial conditions; the
    pairwise McNemar p-values are then Holm-adjusted (`paired_p_adjusted`)."""
    from evo0_eval.stats.omnibus import cochran_q

    if len(info.policies) < 3:
        return []
    out = []
    for col in info.columns:
        pats = patterns.get(col.key)
        if col.ordinal or not pats:
            continue
        res = cochran_q(pats)
        out.append(
            {
                "table": info.name,
                "task": col.task,
                "condition": col.condition,
                "level": col.level,
                "policies": list(info.policies),
                "blocks": res.blocks,
                "q": res.q,
                "p_value": res.p_value,
                "test": res.test,
                "role": "secondary",
            }
        )
    return out
