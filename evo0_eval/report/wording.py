"""Every sentence a report says about which policy is better comes from here.

The rule is code, not style: `verdict` returns "better" or "worse" only when the test that
decides rejected at alpha: the primary test's own p (pooled, or Holm-adjusted when the primary
endpoint is several cells), or a secondary comparison's Holm-adjusted p. Otherwise the result
is "not resolved" and the sentence says what the cell could have detected (its minimum
detectable effect at the observed baseline rate, at 80 % power), never "no difference";
"insufficient" when no test could run.
"""

from __future__ import annotations

from evo0_eval.report.model import Report, SummaryLine
from evo0_eval.report.model_layout import TableInfo
from evo0_eval.report.model_rows import ComparisonRow, PooledRow

BETTER, WORSE, NOT_RESOLVED, INSUFFICIENT = "better", "worse", "not_resolved", "insufficient"
VERDICTS = (BETTER, WORSE, NOT_RESOLVED, INSUFFICIENT)
POWER = 0.8


def verdict(p_decides: float | None, diff: float | None, alpha: float) -> str:
    """The only place a direction is claimed: rejected at alpha, with the sign of diff."""
    if p_decides is None or diff is None:
        return INSUFFICIENT
    if p_decides < alpha and diff > 0:
        return BETTER
    if p_decides < alpha and diff < 0:
        return WORSE
    return NOT_RESOLVED


def deciding_p(c: ComparisonRow) -> float | None:
    """A comparison is decided by its Holm-adjusted p (primary cells share the family)."""
    return c.p_adjusted


def mde_text(p0: float | None, n: int, alpha: float, family: int = 1) -> str:
    """ "could detect only a rise to 80 % (from 30 %) at 80 % power", at n per arm, at the
    level the comparison is judged at: Holm's first step alpha / `family` (the size of its
    Holm family), the step a lone real effect among nulls must pass."""
    if p0 is None or n < 5:
        return ""
    from evo0_eval.stats.power import mde

    res = mde(p0, n, POWER, alpha / max(1, family))
    level = f" (Holm's first step, alpha {alpha:g}/{family})" if family > 1 else ""
    if res.p2_up is None and res.p2_down is None:
        return (
            f"with {n} trials per arm no change from the baseline's {p0:.0%} is "
            f"detectable at {POWER:.0%} power{level}"
        )
    found = [
        f"a {word} to {p:.0%}"
        for word, p in (("rise", res.p2_up), ("fall", res.p2_down))
        if p is not None
    ]
    none_up = " (no rise above it is detectable)" if res.p2_up is None else ""
    return (
        f"with {n} trials per arm it could detect only {' or '.join(found)} from the "
        f"baseline's {p0:.0%}{none_up} at {POWER:.0%} power{level}"
    )


def _names(info: TableInfo, policy: str, ref: str) -> str:
    return f"{info.labels.get(policy, policy)} vs {info.labels.get(ref, ref)}"


def comparison_sentence(
    info: TableInfo, c: ComparisonRow, alpha: float, family: int = 1
) -> tuple[str, str]:
    v = verdict(deciding_p(c), c.diff, alpha)
    where = "/".join(
        x for x in (c.task, c.condition, c.level if c.level != c.condition else None) if x
    )
    who = _names(info, c.policy, c.baseline)
    p = c.p_adjusted
    if v == INSUFFICIENT:
        return v, f"{who}, {where} {c.metric}: insufficient: {c.test}."
    # A stopped cell's row carries its sequential p, adjusted by its share of alpha: the
    # sentence names that test, so it cites exactly what the comparisons table shows.
    which = (
        "Holm p"
        if c.p_source != "sequential"
        else f"{c.test.split(' (')[0]} p {c.p_value:.3g}, Holm p"
    )
    if v in (BETTER, WORSE):
        return v, (
            f"{who}, {where} {c.metric}: {info.labels.get(c.policy, c.policy)} is "
            f"{v} (diff {c.diff:+.3g}, {which} = {p:.3g} < {alpha})."
        )
    text = f"{who}, {where} {c.metric}: not resolved ({which} = {p:.3g})"
    if c.k0 is not None and c.n0:
        extra = mde_text(c.k0 / c.n0, min(c.n1, c.n0), alpha, family)
        text += f"; {extra}" if extra else ""
    return v, text + "."


def pooled_sentence(
    info: TableInfo, r: PooledRow, alpha: float, total_n0: int, p0: float | None, family: int = 1
) -> tuple[str, str]:
    p = r.p_adjusted
    # the CMH's direction is its pooled odds ratio's; a paired or sequential test's is the
    # sign of its paired difference (discordant pairs won minus lost)
    paired = r.paired or r.p_source == "sequential"
    direction = r.odds_ratio - 1 if r.odds_ratio is not None and not paired else r.diff
    v = verdict(p, direction, alpha)
    who = _names(info, r.policy, r.baseline)
    if v == INSUFFICIENT:
        return v, f"{who}, pooled over {r.strata} cell(s): insufficient: {r.test}."
    if v in (BETTER, WORSE):
        return v, (
            f"{who}, pooled over {r.strata} cell(s): {info.labels.get(r.policy, r.policy)}"
            f" is {v} (p = {p:.3g} < {alpha}, {r.test}{_interval(r)})."
        )
    extra = mde_text(p0, total_n0, alpha, family)
    return v, (
        f"{who}, pooled over {r.strata} cell(s): not resolved (p = {p:.3g})"
        + (f"; roughly, {extra}" if extra else "")
        + "."
    )


def _interval(r: PooledRow) -> str:
    if r.diff is None or r.diff_ci_low is None or r.diff_ci_high is None:
        return ""
    what = "repeated CI" if r.p_source == "sequential" else "paired difference"
    return f"; {what} {r.diff:+.3f} [{r.diff_ci_low:+.3f}, {r.diff_ci_high:+.3f}]"


def family_size(report: Report, info: TableInfo) -> int:
    """The members of the Holm family the table's comparisons are judged in (the table, or
    every table of its protocol under `analysis.family: protocol`)."""
    tables = (
        [info]
        if info.analysis.get("family", "table") == "table"
        else [t for t in report.tables if t.protocol == info.protocol]
    )
    return max(1, sum(1 for t in tables for c in report.comparisons_of(t.name) if c.in_family))


def table_summary(report: Report, info: TableInfo) -> list[SummaryLine]:
    alpha = float(info.analysis.get("alpha", 0.05))
    out = []
    every = report.comparisons_of(info.name)
    comps = [c for c in every if c.in_family and c.role != "descriptive"]
    for r in (r for r in report.pooled if r.table == info.name):
        base = [
            c
            for c in comps
            if c.policy == r.policy
            and c.baseline == r.baseline
            and c.k0 is not None
            and c.metric == _metric(info, c)
        ]
        n0 = sum(c.n0 for c in base)
        p0 = sum(c.k0 or 0 for c in base) / n0 if n0 else None
        pooled_family = sum(1 for x in report.pooled if x.table == info.name)
        v, text = pooled_sentence(info, r, alpha, n0, p0, pooled_family)
        out.append(SummaryLine(info.name, f"{r.role}: pooled {r.policy}", v, text))
    family = family_size(report, info)
    for c in comps:
        v, text = comparison_sentence(info, c, alpha, family)
        if c.role == "primary" or v in (BETTER, WORSE):
            out.append(
                SummaryLine(
                    info.name,
                    f"{c.role}: {c.task}/{c.condition or '-'}/"
                    f"{c.level or '-'} {c.metric} {c.policy}",
                    v,
                    text,
                )
            )
    quiet = sum(
        1
        for c in comps
        if c.role == "secondary" and verdict(deciding_p(c), c.diff, alpha) not in (BETTER, WORSE)
    )
    if quiet:
        out.append(
            SummaryLine(
                info.name,
                "secondary",
                NOT_RESOLVED,
                f"{quiet} secondary comparison(s) not resolved after Holm "
                "(not evidence that the policies are equal).",
            )
        )
    described = sum(1 for c in every if c.role == "descriptive")
    if described:
        out.append(
            SummaryLine(
                info.name,
                "descriptive",
                NOT_RESOLVED,
                f"{described} comparison(s) on sequentially stopped data are descriptive "
                "only (fixed-n p, not a test: the stopping rule decided those data).",
            )
        )
    if not any(s.scope.startswith("primary") for s in out):
        out.insert(
            0,
            SummaryLine(
                info.name,
                "primary",
                INSUFFICIENT,
                "No primary test could run (no binary cells or no trials).",
            ),
        )
    return out


def _metric(info: TableInfo, c: ComparisonRow) -> str:
    return next(
        col.primary_metric for col in info.columns if col.key == (c.task, c.condition, c.level)
    )


def summarize(report: Report) -> list[SummaryLine]:
    """Primary line(s) first per table, resolved secondary results, then one line across
    tables when there are several."""
    out = []
    for info in report.tables:
        out += table_summary(report, info)
    if len(report.tables) > 1:
        prim = [s for s in out if s.scope.startswith("primary")]
        resolved = sum(1 for s in prim if s.verdict in (BETTER, WORSE))
        kinds = {s.verdict for s in prim}
        overall = kinds.pop() if len(kinds) == 1 else NOT_RESOLVED
        out.append(
            SummaryLine(
                "*",
                "across tables",
                overall,
                f"Across {len(report.tables)} tables: {resolved} of {len(prim)} primary result(s) "
                "resolved (each table's primary test at its own alpha).",
            )
        )
    return out
