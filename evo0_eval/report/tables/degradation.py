"""Robustness as degradation: for a table with a base condition, each policy's drop from base
per disturbance level and pooled per family (condition), and the test of the interaction
"compared degrades less than the baseline" (`stats.degradation`).

The design decides the test, never the result: with pairs recorded for the base cell and
every disturbed cell of the row (both policies from the same initial condition) the
discordant-pair test, else the independent-arm one. The Holm family is declared here, before
any data: every interaction row of the table (each compared policy against the baseline, at
each level of each family, plus each family of two or more levels pooled; a one-level
family's pooled row would repeat its level row, so it has none). Ring-scored tasks are left
out with a note: a mean ring score has no exact interaction test here.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import replace

from evo0_eval import stats
from evo0_eval.report.model import Report
from evo0_eval.report.model_degradation import DegradationRow, InteractionRow
from evo0_eval.report.model_layout import Column, TableInfo
from evo0_eval.report.model_rows import CellRow
from evo0_eval.stats import degradation as deg

Pairs = tuple[int, int, int, int]  # (both, only policy, only baseline, neither)
CellOf = Callable[[Column, str], CellRow | None]  # a column's primary-metric row of a policy


def attach_degradation(report: Report, pairs: Mapping[str, Mapping[tuple, Pairs]]) -> None:
    """Fill `report.degradation` and `report.interaction` for every condition table with a
    base condition (`pairs`: table name -> the build's per-cell pair counts). Rows already
    there are replaced, so a caller that relabels the policies can word them again."""
    report.degradation, report.interaction = [], []
    for info in report.tables:
        if info.kind != "conditions" or info.base_condition is None:
            continue
        drops, tests, notes = _table(report, info, pairs.get(info.name, {}))
        alpha = float(info.analysis.get("alpha", 0.05))
        adjusted = stats.holm([t.p for t in tests])
        tests = [replace(t, p_adjusted=p, family=len(tests)) for t, p in zip(tests, adjusted)]
        index = {(d.condition, d.level, d.policy, d.task): d for d in drops}
        tests = [replace(t, text=sentence(t, info, index, alpha)) for t in tests]
        report.degradation.extend(drops)
        report.interaction.extend(tests)
        report.notes.extend(notes)


def families(info: TableInfo) -> list[tuple[Column, str, list[Column]]]:
    """(base column, condition, its disturbed columns) per task, in the table's order."""
    out: list[tuple[Column, str, list[Column]]] = []
    for task in dict.fromkeys(c.task for c in info.columns):
        cols = [c for c in info.columns if c.task == task]
        base = next((c for c in cols if c.condition == info.base_condition), None)
        if base is None:
            continue
        groups: dict[str, list[Column]] = {}
        for c in cols:
            if c.condition is not None and c.condition != info.base_condition:
                groups.setdefault(c.condition, []).append(c)
        out.extend((base, cond, members) for cond, members in groups.items())
    return out


def _table(
    report: Report, info: TableInfo, pairs: Mapping[tuple, Pairs]
) -> tuple[list[DegradationRow], list[InteractionRow], list[str]]:
    idx = report.index()
    drops: list[DegradationRow] = []
    tests: list[InteractionRow] = []
    ordinal: list[str] = []

    def cell(col: Column, policy: str) -> CellRow | None:
        return idx.get((info.name, col.key, policy, col.primary_metric))

    for base, cond, members in families(info):
        if base.ordinal or any(c.ordinal for c in members):
            ordinal.append(base.task)
            continue
        groups = [(c.level, [c]) for c in members]
        if len(members) > 1:
            groups.append((None, members))
        for level, cols in groups:
            for policy in info.policies:
                drops.append(_drop(info, base, cond, level, policy, cell, cols))
            for policy in info.policies[1:]:
                tests.append(_test(info, base, cond, level, policy, cell, cols, pairs))
    notes = [
        f"{info.name}: task {task} is ring-scored: left out of the degradation analysis "
        "(a mean ring score has no exact interaction test here)"
        for task in dict.fromkeys(ordinal)
    ]
    return drops, tests, notes


def _kn(row: CellRow | None) -> tuple[int, int]:
    return (row.k or 0, row.n) if row is not None else (0, 0)


def _drop(
    info: TableInfo,
    base: Column,
    cond: str,
    level: str | None,
    policy: str,
    cell: CellOf,
    cols: list[Column],
) -> DegradationRow:
    kb, nb, k, n = _sums(base, cols, policy, cell)
    value, low, high = deg.drop(kb, nb, k, n)
    return DegradationRow(
        table=info.name,
        task=base.task,
        condition=cond,
        level=level,
        policy=policy,
        label=info.labels.get(policy, policy),
        drop=_f(value),
        drop_ci_low=_f(low),
        drop_ci_high=_f(high),
        k_base=kb,
        n_base=nb,
        k=k,
        n=n,
    )


def _test(
    info: TableInfo,
    base: Column,
    cond: str,
    level: str | None,
    policy: str,
    cell: CellOf,
    cols: list[Column],
    pairs: Mapping[tuple, Pairs],
) -> InteractionRow:
    ref = info.baseline
    keys = [(*c.key, policy, ref) for c in (base, *cols)]
    if all(k in pairs for k in keys):
        wins = [(pairs[k][1], pairs[k][2]) for k in keys]
        res = deg.interaction_paired(wins[0], wins[1:])
    else:
        arms = [(*_kn(cell(c, policy)), *_kn(cell(c, ref))) for c in (base, *cols)]
        res = deg.interaction_independent(arms[0], arms[1:])
    mine, theirs = (_pooled_drop(base, cols, p, cell) for p in (policy, ref))
    diff = mine - theirs if mine is not None and theirs is not None else None
    return InteractionRow(
        table=info.name,
        task=base.task,
        condition=cond,
        level=level,
        compared=policy,
        reference=ref,
        diff_in_drop=diff,
        p=res.p_value,
        p_adjusted=None,
        test=res.test,
        paired=res.test == deg.PAIRED_TEST or res.test.startswith(deg.PAIRED_TEST + ":"),
        direction=res.direction,
        levels=len(cols),
    )


def _sums(base: Column, cols: list[Column], policy: str, cell: CellOf) -> tuple[int, int, int, int]:
    """(base successes, base trials, disturbed successes, disturbed trials) of a policy, the
    disturbed cells (one level, or a family's levels) pooled."""
    kb, nb = _kn(cell(base, policy))
    k = sum(_kn(cell(c, policy))[0] for c in cols)
    n = sum(_kn(cell(c, policy))[1] for c in cols)
    return kb, nb, k, n


def _pooled_drop(base: Column, cols: list[Column], policy: str, cell: CellOf) -> float | None:
    kb, nb, k, n = _sums(base, cols, policy, cell)
    return kb / nb - k / n if nb and n else None


def where_text(info: TableInfo, task: str, condition: str, level: str | None) -> str:
    """'Camera viewpoint variation: 10 degrees up', or '... (pooled over 2 levels)'."""
    cols = [c for c in info.columns if c.condition == condition and c.task == task]
    title = (cols[0].condition_title if cols else "") or condition
    if level is None:
        return f"{title} (pooled over {len(cols)} levels)"
    col = next((c for c in cols if c.level == level), None)
    shown = col.level_title if col is not None and col.level_title else ""
    return f"{title}: {shown}" if shown and level != condition else title


def sentence(
    row: InteractionRow, info: TableInfo, drops: Mapping[tuple, DegradationRow], alpha: float
) -> str:
    """The claim the row supports, and no more: "degraded less" (or more) only where the
    Holm-adjusted p is below alpha AND the drops in points point the way the test does (the
    test is on the log-odds scale); otherwise "no evidence of a difference in degradation"."""
    a = drops.get((row.condition, row.level, row.compared, row.task))
    b = drops.get((row.condition, row.level, row.reference, row.task))
    name_a = info.labels.get(row.compared, row.compared)
    name_b = info.labels.get(row.reference, row.reference)
    where = where_text(info, row.task, row.condition, row.level)
    if len({c.task for c in info.columns}) > 1:
        where = f"{row.task}: {where}"
    p = _p(row.p_adjusted)
    if a is None or b is None or a.drop is None or b.drop is None:
        return f"{name_a} vs {name_b} under {where}: no drop to compare (a cell has no trials)."
    points = f"drop {_pts(a.drop)} vs {_pts(b.drop)} points"
    detail = f"interaction p = {p} (odds scale, Holm over {row.family}; {row.test})"
    significant = row.p_adjusted is not None and row.p_adjusted < alpha
    sign = (
        0
        if row.diff_in_drop is None or abs(row.diff_in_drop) < 1e-12
        else (1 if row.diff_in_drop > 0 else -1)
    )
    if significant and sign != 0 and sign == row.direction:
        verb = "less" if sign < 0 else "more"
        return f"{name_a} degraded {verb} than {name_b} under {where}: {points}, {detail}."
    if significant:
        return (
            f"{name_a} vs {name_b} under {where}: the interaction test rejects on the odds "
            f"scale but the drops in points ({points}) do not point the same way; no claim "
            f"on degradation, {detail}."
        )
    return (
        f"No evidence of a difference in degradation between {name_a} and {name_b} under "
        f"{where}: {points}, {detail}."
    )


def _pts(x: float) -> str:
    return f"{100 * x:.0f}"


def _p(p: float | None) -> str:
    if p is None:
        return "–"
    return "<0.001" if p < 0.001 else f"{p:.3g}"


def _f(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None
