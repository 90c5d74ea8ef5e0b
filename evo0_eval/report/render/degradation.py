"""Robustness as degradation, drawn: the grid of each policy's drop from base with the
interaction tests beside it, and one plot per task of the drops with their intervals.
Both read only `report.degradation` and `report.interaction` (one analysis, built once)."""

from __future__ import annotations

import re
from typing import Any

from evo0_eval.report.model import Report
from evo0_eval.report.model_degradation import DegradationRow
from evo0_eval.report.model_layout import TableInfo
from evo0_eval.report.render.layout import Grid, GridCell, GridRow, pval

METHOD_NOTE = (
    "Drop: base rate minus disturbed rate in percentage points (positive: the disturbance "
    "hurt), Newcombe 95% interval (unadjusted); a family's pooled row pools its levels' "
    "trials. Interaction: exact conditional test of the policy x condition term of a "
    "logistic model (log-odds scale; discordant pairs when pairs are recorded, else "
    "independent arms), two-sided, Holm over every interaction row of the table."
)


def _pts(x: float | None, sign: bool = False) -> str:
    if x is None:
        return "–"
    if abs(100 * x) < 0.5:
        return "0"
    return f"{100 * x:+.0f}" if sign else f"{100 * x:.0f}"


def _groups(report: Report, info: TableInfo) -> list[tuple[tuple, list[DegradationRow]]]:
    """(task, condition, level) -> its drops (one per policy), in the report's order."""
    out: dict[tuple, list[DegradationRow]] = {}
    for d in report.degradation:
        if d.table == info.name:
            out.setdefault((d.task, d.condition, d.level), []).append(d)
    return list(out.items())


def degradation_grid(report: Report, info: TableInfo) -> Grid | None:
    groups = _groups(report, info)
    if not groups:
        return None
    tests = {
        (t.task, t.condition, t.level, t.compared): t
        for t in report.interaction
        if t.table == info.name
    }
    compared = info.policies[1:]
    several = len(compared) > 1
    header = [
        "Disturbance",
        "Level",
        *[f"{info.labels.get(p, p)} drop [95% CI]" for p in info.policies],
    ]
    for p in compared:
        tail = f" ({info.labels.get(p, p)})" if several else ""
        header += [f"Diff in drop{tail}", f"p{tail}", f"p (Holm){tail}"]
    grid = Grid(
        f"{info.name}-degradation",
        f"{info.name}: degradation from {info.base_condition}",
        tuple(header),
        label_columns=2,
    )
    multi_task = len({c.task for c in info.columns}) > 1
    alpha = float(info.analysis.get("alpha", 0.05))
    for (task, cond, level), drops in groups:
        by_policy = {d.policy: d for d in drops}
        cells = [
            GridCell(f"{task}: {cond}" if multi_task else cond),
            GridCell(level if level is not None else "pooled"),
        ]
        for p in info.policies:
            d = by_policy.get(p)
            text = _pts(d.drop) if d else "–"
            ci = (
                f"[{_pts(d.drop_ci_low)}, {_pts(d.drop_ci_high)}]"
                if d and d.drop is not None
                else ""
            )
            cells.append(
                GridCell(text, counts=f"{d.k_base}/{d.n_base} → {d.k}/{d.n}" if d else "", ci=ci)
            )
        for p in compared:
            t = tests.get((task, cond, level, p))
            adj = t.p_adjusted if t else None
            cells += [
                GridCell(_pts(t.diff_in_drop, sign=True) if t else "–"),
                GridCell(pval(t.p) if t else "–"),
                GridCell(pval(adj), bold=adj is not None and adj < alpha),
            ]
        grid.rows.append(GridRow(tuple(cells), rule_above=level is None))
    grid.notes.append(METHOD_NOTE)
    grid.notes += [t.text for t in tests.values() if t.text]
    return grid


def drop_plots(report: Report, info: TableInfo) -> list[tuple[str, Any]]:
    """One figure per task: each policy's drop per level and pooled family, with its
    Newcombe interval, 0 = no degradation (the degradation curves show the rates)."""
    from matplotlib.figure import Figure

    groups = _groups(report, info)
    tasks = list(dict.fromkeys(key[0] for key, _ in groups))
    out = []
    for task in tasks:
        mine = [(key, drops) for key, drops in groups if key[0] == task]
        fig = Figure(figsize=(max(5.5, 0.9 * len(mine) + 2), 3.8), dpi=100, layout="constrained")
        ax = fig.add_subplot()
        width = 0.8 / len(info.policies)
        for i, policy in enumerate(info.policies):
            xs, ys, lo, hi = [], [], [], []
            for j, (_key, drops) in enumerate(mine):
                d = next((d for d in drops if d.policy == policy), None)
                if d is None or d.drop is None:
                    continue
                xs.append(j + (i - (len(info.policies) - 1) / 2) * width)
                ys.append(100 * d.drop)
                lo.append(100 * (d.drop - (d.drop_ci_low if d.drop_ci_low is not None else d.drop)))
                hi.append(
                    100 * ((d.drop_ci_high if d.drop_ci_high is not None else d.drop) - d.drop)
                )
            ax.errorbar(
                xs, ys, yerr=[lo, hi], fmt="o", capsize=3, label=info.labels.get(policy, policy)
            )
        ax.axhline(0, color="grey", linewidth=0.8)
        ax.set_xticks(
            range(len(mine)),
            [f"{k[1]} / {k[2]}" if k[2] is not None else f"{k[1]} (pooled)" for k, _ in mine],
            rotation=30,
            ha="right",
        )
        ax.set_ylim(-105, 105)
        ax.set_ylabel("drop from base (points), Newcombe 95% CI")
        ax.set_title(f"{info.name}: drop from {info.base_condition}\n{task}", fontsize="medium")
        ax.legend(fontsize="small")
        name = "drop" if len(tasks) == 1 else "drop-" + re.sub(r"[^A-Za-z0-9_.-]+", "-", task)
        out.append((name, fig))
    return out


def degradation_grids(report: Report, info: TableInfo) -> list[Grid]:
    grid = degradation_grid(report, info)
    return [grid] if grid is not None else []
