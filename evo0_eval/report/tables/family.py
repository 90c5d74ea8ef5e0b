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
from evo0_eval.report.model import ComparisonRow, PooledRow, TableInfo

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


def with_roles(info: TableInfo, comps: list[ComparisonRow]) -> list[ComparisonRow]:
    metrics: dict[tuple[str, str | None, str | None], str] = {
        col.key: col.primary_metric for col in info.columns
    }
    out = []
    for c in comps:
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
        ps = [(c.p_value if c.p_value is not None else 1.0) if c.in_family else None for c in comps]
        adjusted = stats.holm(ps)
        paired = stats.holm([c.paired_p for c in comps])  # pairwise exact McNemar, Holm
        out[key] = [
            replace(c, p_adjusted=p if c.p_value is not None else None, paired_p_adjusted=q)
            if c.in_family
            else replace(c, p_adjusted=None, paired_p_adjusted=q)
            for c, p, q in zip(comps, adjusted, paired)
        ]
    return out


def family_why(info: TableInfo, comps: list[ComparisonRow], tables: int) -> str:
    fam = [c for c in comps if c.in_family]
    untested = sum(1 for c in fam if c.p_value is None)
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
    return why + "."


def pooled_roles(info: TableInfo, rows: list[PooledRow]) -> list[PooledRow]:
    role = "primary" if info.analysis.get("primary", "pooled") == "pooled" else "secondary"
    adjusted = stats.holm([r.p_value for r in rows]) if len(rows) > 1 else [r.p_value for r in rows]
    return [replace(r, role=role, p_adjusted=p) for r, p in zip(rows, adjusted)]
