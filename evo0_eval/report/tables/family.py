"""Which comparisons are primary, which are secondary, and which Holm family adjusts them:
all from the protocol's `analysis:` block, never from the data.

A planned comparison whose cell ends with too few valid trials (after invalid ones) stays in
the family with p = 1, so invalidating trials can never shrink the family and make the
other claims easier to pass. Comparisons without a planned test (a published mean with no
per-trial scores) are not in it.
"""

from __future__ import annotations

from dataclasses import replace

from evo0_eval import stats
from evo0_eval.report.model_layout import TableInfo
from evo0_eval.report.model_rows import ComparisonRow, PooledRow

UNPLANNED_PREFIX = "no test: published mean only"


def comparison_id(c: ComparisonRow) -> str:
    level = c.level if c.level != c.condition else None
    where = "/".join(x for x in (c.task, c.condition, level) if x)
    return f"{where}:{c.metric}:{c.policy} vs {c.baseline}"


def planned(c: ComparisonRow) -> bool:
    return not c.test.startswith(UNPLANNED_PREFIX)


def is_primary(info: TableInfo, c: ComparisonRow, primary_metric: str) -> bool:
    """`primary: cells` makes every baseline comparison of a cell's compared metric primary;
    a list names the cells; `pooled` leaves every cell secondary."""
    primary = info.analysis.get("primary", "pooled")
    if c.baseline != info.baseline or c.metric != primary_metric or not planned(c):
        return False
    if primary == "cells":
        return True
    if isinstance(primary, list):
        return any(
            (p.get("task"), p.get("condition"), p.get("level")) == (c.task, c.condition, c.level)
            for p in primary
        )
    return False


def with_roles(
    info: TableInfo, comps: list[ComparisonRow], exploratory: frozenset = frozenset()
) -> list[ComparisonRow]:
    """Roles from the protocol; the (policy, reference) pairs in `exploratory` (a report-time
    `--baseline`) are exploratory: outside every family, never a verdict."""
    metrics: dict[tuple[str, str | None, str | None], str] = {
        col.key: col.primary_metric for col in info.columns
    }
    out = []
    for c in comps:
        if (c.policy, c.baseline) in exploratory:
            out.append(replace(c, role="exploratory", in_family=False))
            continue
        role = (
            "primary"
            if is_primary(info, c, metrics[(c.task, c.condition, c.level)])
            else "secondary"
        )
        out.append(replace(c, role=role, in_family=planned(c)))
    return out


def adjust(groups: dict[str, list[ComparisonRow]]) -> dict[str, list[ComparisonRow]]:
    """Holm over each family; untestable planned comparisons enter with p = 1."""
    out = {}
    for key, comps in groups.items():
        ps = [family_p(c) for c in comps]
        adjusted = stats.holm(ps)
        paired = stats.holm([c.paired_p for c in comps])  # pairwise exact McNemar, Holm
        out[key] = [
            replace(c, p_adjusted=p if decides(c) else None, paired_p_adjusted=q, p_in_family=e)
            if c.in_family
            else replace(c, p_adjusted=None, paired_p_adjusted=q)
            for c, p, q, e in zip(comps, adjusted, paired, ps)
        ]
    return out


def family_p(c: ComparisonRow) -> float | None:
    """What a member enters Holm with: its p (a stopped cell's sequential p), or 1 when it
    has none or is descriptive (fixed-n on sequentially stopped data), so the family keeps
    its declared size whatever the data did."""
    if not c.in_family:
        return None
    return 1.0 if c.p_value is None or c.p_source == "descriptive" else c.p_value


def decides(c: ComparisonRow) -> bool:
    """A row whose adjusted p may decide a claim: planned, tested, not descriptive."""
    return c.in_family and c.p_value is not None and c.p_source != "descriptive"


def members(comps: list[ComparisonRow]) -> tuple[tuple[str, float | None, str], ...]:
    """Each family member with the p it entered with and where that p comes from."""
    return tuple((comparison_id(c), c.p_in_family, _source(c)) for c in comps if c.in_family)


def _source(c: ComparisonRow) -> str:
    if c.p_source == "descriptive":
        return "descriptive (fixed-n on stopped data), entered at 1"
    if c.p_value is None:
        return "untestable, entered at 1"
    return c.p_source


def family_why(info: TableInfo, comps: list[ComparisonRow], tables: int) -> str:
    fam = [c for c in comps if c.in_family]
    untested = sum(1 for c in fam if c.p_value is None and c.p_source != "descriptive")
    scope = (
        "every planned comparison of the table"
        if info.analysis.get("family", "table") == "table"
        else f"every planned comparison of protocol {info.protocol} ({tables} table(s))"
    )
    why = (
        f"Holm family from the protocol (analysis.family: "
        f"{info.analysis.get('family', 'table')}): {scope}, {len(fam)} comparison(s): "
        f"{len(info.policies) - 1} compared polic(ies) listed in the protocol × its cells"
        + (" × stages" if any(col.per_stage for col in info.columns) else "")
    )
    if untested:
        why += f"; {untested} without enough valid trials stay in it with p = 1"
    sequential = sum(1 for c in fam if c.p_source == "sequential")
    descriptive = sum(1 for c in fam if c.p_source == "descriptive")
    if sequential:
        why += f"; {sequential} stopped by the stopping rule enter with their sequential p"
    if descriptive:
        why += (
            f"; {descriptive} on sequentially stopped data but not decided by the rule are "
            "descriptive and stay in it with p = 1"
        )
    return why + "."


def pooled_roles(info: TableInfo, rows: list[PooledRow]) -> list[PooledRow]:
    """The pooled rows' roles: primary under `primary: pooled`, and a `scope: primary`
    stopping decision is the PRIMARY result whatever `primary` says (the rule decided it)."""
    role = "primary" if info.analysis.get("primary", "pooled") == "pooled" else "secondary"
    adjusted = stats.holm([r.p_value for r in rows]) if len(rows) > 1 else [r.p_value for r in rows]
    return [
        replace(r, role="primary" if r.p_source == "sequential" else role, p_adjusted=p)
        for r, p in zip(rows, adjusted)
    ]
