"""The pooled primary endpoint of a table: one stratified test per compared policy over its
binary cells (staged cells by overall success; ring scores never join it).

Which test is the protocol's choice (`analysis.paired`), never the data's: with recorded pairs
(both policies ran from the same initial conditions) the stratified exact McNemar over the
pairs with Tango's interval (`stats.paired.compare_paired_strata`), otherwise the
Cochran-Mantel-Haenszel test over independent arms (`stats.pooled_stratified`). A `Part` of
`report.tables.build` is read by attribute (counts, pairs, and why pairs are missing).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

from evo0_eval import stats
from evo0_eval.report.model_layout import TableInfo
from evo0_eval.report.model_rows import CellRow, PooledRow


def pooled_rows(info: TableInfo, cells: list[CellRow], part: Any) -> list[PooledRow]:
    """One stratified test per compared policy over the table's binary cells (staged cells by
    overall success); ring scores never join it. Strata that share random draws (common
    random numbers) are not independent: no pooled p then, and the row says why."""
    index = {((c.task, c.condition, c.level), c.policy, c.metric): c for c in cells}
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
        row = _paired_pooled(info, part, policy) if paired_design(info, part, policy) else None
        if row is None:
            res = stats.pooled_stratified(strata)
            k1, n1 = sum(s[0] for s in strata), sum(s[1] for s in strata)
            k0, n0 = sum(s[2] for s in strata), sum(s[3] for s in strata)
            row = PooledRow(
                table=info.name,
                policy=policy,
                baseline=info.baseline,
                p_value=res.p_value,
                test=res.test,
                odds_ratio=res.odds_ratio,
                strata=len(strata),
                diff=k1 / n1 - k0 / n0 if n1 and n0 else None,
            )
        if part.correlated and len(strata) > 1:
            row = replace(row, p_value=None, test=f"no pooled test: {part.correlated}")
        out.append(replace(row, warning=_shared_strata(info, len(strata))))
    return out


def paired_design(info: TableInfo, part: Any, policy: str) -> bool:
    """Whether the primary is paired: `analysis.paired` decides, never the outcomes. `auto`
    pairs when the design recorded pairs (shared initial conditions, each run once per
    policy, not skipped for size) in every binary cell with trials in both arms; `yes`
    always (without pairs the primary is then untestable, not silently unpaired)."""
    mode = info.analysis.get("paired", "auto")
    if mode == "yes":
        return True
    if mode != "auto" or part.unpaired_reason or part.paired_skipped:
        return False
    ran = [
        col.key
        for col in info.columns
        if not col.ordinal
        and all(
            (c := part.counts.get((*col.key, who))) is not None and c.n > 0
            for who in (policy, info.baseline)
        )
    ]
    return bool(ran) and all((*key, policy, info.baseline) in part.pairs for key in ran)


def _paired_pooled(info: TableInfo, part: Any, policy: str) -> PooledRow:
    """The stratified paired test over the table's binary cells (stats.paired)."""
    from evo0_eval.stats.paired import compare_paired_strata

    cols = [col for col in info.columns if not col.ordinal]
    strata = []
    for col in cols:
        n11, n10, n01, n00 = part.pairs.get((*col.key, policy, info.baseline)) or (0, 0, 0, 0)
        strata.append((n10, n01, n11 + n10 + n01 + n00))
    why = part.unpaired_reason or ("campaign too large for the pairing join" * part.paired_skipped)
    res = compare_paired_strata(strata)
    b, c, n = (sum(s[i] for s in strata) for i in range(3))
    return PooledRow(
        table=info.name,
        policy=policy,
        baseline=info.baseline,
        p_value=None if why else res.p_value,
        test=f"no paired test: {why} (analysis.paired: yes)" if why else res.test,
        odds_ratio=b / c if c else None,  # the matched-pairs Mantel-Haenszel odds ratio
        strata=len(cols),
        diff=_f(res.diff),
        diff_ci_low=_f(res.diff_ci_low),
        diff_ci_high=_f(res.diff_ci_high),
        paired=True,
        pairs=n,
    )


def _shared_strata(info: TableInfo, strata: int) -> str:
    """Cells of one task under several conditions reuse its initial conditions (same labels,
    and in sim the same layouts): the pooled test assumes the strata are independent."""
    tasks = [col.task for col in info.columns if not col.ordinal]
    if strata > 1 and len(set(tasks)) < len(tasks):
        return (
            "strata of the same task share initial conditions; the pooled test treats "
            "them as independent"
        )
    return ""


def _f(x: float | None) -> float | None:
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else float(x)
