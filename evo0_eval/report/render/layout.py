"""Table layouts shared by every renderer: a `Grid` of plain-text cells with bold flags.

Task tables follow the paper's Table I (a row per policy, a column per task with its trial
count, then the descriptive Average); condition tables follow Table II (condition and level
rows, base first, a column per policy; staged scores one row per stage). The best policy of
each cell is bold, ties are not (as in the paper). Text here is raw; renderers escape it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from evo0_eval.report.model import Report
from evo0_eval.report.model_layout import Column, TableInfo
from evo0_eval.report.model_rows import CellRow

AVERAGE_NOTE = (
    "* Average: unweighted mean of the per-task rates with ring scores as percent "
    "of the maximum, as in the paper; descriptive only (mixes scales), never tested."
)
FEW_MARK = "†"


@dataclass(frozen=True)
class GridCell:
    text: str
    counts: str = ""  # k/n (and invalid trials), always shown
    ci: str = ""  # 95% interval
    bold: bool = False


@dataclass(frozen=True)
class GridRow:
    cells: tuple[GridCell, ...]
    heading: bool = False  # a condition title spanning the row
    rule_above: bool = False


@dataclass
class Grid:
    name: str
    title: str
    header: tuple[str, ...]
    rows: list[GridRow] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    label_columns: int = 1  # leading text columns (left-aligned)
    text_columns: tuple[int, ...] = ()  # further left-aligned (text) columns

    def is_text(self, i: int) -> bool:
        return i < self.label_columns or i in self.text_columns


def pct(x: float | None, digits: int = 1) -> str:
    return "–" if x is None else f"{100 * x:.{digits}f}%"


def num(x: float | None, digits: int = 2) -> str:
    return "–" if x is None else f"{x:.{digits}f}"


def pval(p: float | None) -> str:
    if p is None:
        return "–"
    return "<0.001" if p < 0.001 else f"{p:.3f}"


def cell_text(c: CellRow | None) -> GridCell:
    if c is None or c.n == 0:
        return GridCell("–", counts="no trials" + _invalid(c))
    few = FEW_MARK if c.note.startswith("too few") else ""
    if c.metric == "score":
        text = f"{num(c.value)}/{c.max_score} ({num(c.percent_of_max, 1)}%){few}"
        ci = f"[{num(c.ci_low)}, {num(c.ci_high)}]" if c.ci_low is not None else ""
        return GridCell(text, counts=f"n={c.n}{_invalid(c)}", ci=ci)
    return GridCell(
        f"{pct(c.value)}{few}",
        counts=f"{c.k}/{c.n}{_invalid(c)}",
        ci=f"[{pct(c.ci_low)}, {pct(c.ci_high)}]",
    )


def _invalid(c: CellRow | None) -> str:
    return f"; {c.invalid} invalid" if c is not None and c.invalid else ""


def _sort_value(c: CellRow | None) -> float | None:
    if c is None or c.value is None or c.n == 0:
        return None
    return c.percent_of_max if c.metric == "score" else c.value


def _bold_best(cells: list[CellRow | None]) -> list[bool]:
    """Bold the single best value; a tie (or a missing value) bolds nothing."""
    values = [_sort_value(c) for c in cells]
    known = [v for v in values if v is not None]
    if len(known) < 2:
        return [False] * len(cells)
    best = max(known)
    if known.count(best) > 1:
        return [False] * len(cells)
    return [v == best for v in values]


def _resolved(
    report: Report, info: TableInfo, key: tuple, metric: str, bold: list[bool]
) -> list[bool]:
    """Keep a bold "best" only where the comparison resolved: a compared policy whose
    Holm-adjusted p vs the baseline is below alpha with a positive difference, or the
    baseline when every compared policy is resolved worse than it."""
    alpha = float(info.analysis.get("alpha", 0.05))
    comps = {
        c.policy: c
        for c in report.comparisons_of(info.name)
        if (c.task, c.condition, c.level) == key
        and c.metric == metric
        and c.baseline == info.baseline
    }

    def ok(policy: str, sign: int) -> bool:
        c = comps.get(policy)
        return (
            c is not None
            and c.p_adjusted is not None
            and c.p_adjusted < alpha
            and c.diff is not None
            and c.diff * sign > 0
        )

    out = []
    for policy, b in zip(info.policies, bold):
        if policy == info.baseline:
            b = b and bool(comps) and all(ok(p, -1) for p in comps)
        else:
            b = b and ok(policy, +1)
        out.append(b)
    return out


def main_grid(report: Report, info: TableInfo) -> Grid:
    return task_grid(report, info) if info.kind == "tasks" else condition_grid(report, info)


def task_grid(report: Report, info: TableInfo) -> Grid:
    idx = report.index()
    averages = {a.policy: a for a in report.averages if a.table == info.name}
    header = (
        "Policy",
        *[f"{c.task} ({c.trials})" for c in info.columns],
        f"Average ({sum(c.trials for c in info.columns)})*",
    )
    per_col = [
        [idx.get((info.name, col.key, p, col.primary_metric)) for p in info.policies]
        for col in info.columns
    ]
    bold = [
        _resolved(report, info, col.key, col.primary_metric, _bold_best(cells))
        for col, cells in zip(info.columns, per_col)
    ]
    avg_vals = [averages[p].value if p in averages else None for p in info.policies]
    avg_bold = [False] * len(avg_vals)  # the Average is descriptive, never tested
    rows = []
    for i, policy in enumerate(info.policies):
        cells = [GridCell(info.labels.get(policy, policy))]
        for j in range(len(info.columns)):
            g = cell_text(per_col[j][i])
            cells.append(GridCell(g.text, g.counts, g.ci, bold[j][i]))
        cells.append(GridCell(pct(avg_vals[i]) + "*", bold=avg_bold[i]))
        rows.append(GridRow(tuple(cells)))
    grid = Grid(info.name, info.title, header, rows)
    grid.notes.append(AVERAGE_NOTE)
    if any(c.per_stage for c in info.columns):
        grid.notes.append(
            "Staged tasks show overall success (the last stage); stages are in "
            "the JSON and CSV output."
        )
    grid.notes.extend(_common_notes(report, info))
    return grid


def condition_grid(report: Report, info: TableInfo) -> Grid:
    idx = report.index()
    multi_task = len({c.task for c in info.columns}) > 1
    header = ("Condition", "Level", *[info.labels.get(p, p) for p in info.policies])
    grid = Grid(info.name, info.title, header, label_columns=2)
    last_group = None
    for col in info.columns:
        group = (col.task, col.condition) if multi_task else col.condition
        title = col.condition_title or col.condition or col.task_title
        if multi_task:
            title = f"{col.task}: {title}"
        simple = not col.level_title and len(col.metrics) == 1
        if group != last_group and not simple:
            grid.rows.append(GridRow((GridCell(title),), heading=True, rule_above=True))
        for metric in col.metrics:
            cells = [idx.get((info.name, col.key, p, metric)) for p in info.policies]
            label = _row_label(col, metric)
            first = GridCell(title if simple else "")
            out = [first, GridCell(label)]
            for c, b in zip(cells, _resolved(report, info, col.key, metric, _bold_best(cells))):
                g = cell_text(c)
                out.append(GridCell(g.text, g.counts, g.ci, b))
            grid.rows.append(GridRow(tuple(out), rule_above=simple and group != last_group))
        last_group = group
    grid.notes.extend(_common_notes(report, info))
    return grid


def _row_label(col: Column, metric: str) -> str:
    parts = [col.level_title] if col.level_title else []
    if col.per_stage:
        parts.append(f"{metric} (overall)" if metric == col.primary_metric else metric)
    return ": ".join(parts)


def _common_notes(report: Report, info: TableInfo) -> list[str]:
    notes = [
        "Cells: rate (successes/valid trials) [Wilson 95% interval]; ring scores: mean/max "
        "(percent of max) [bootstrap 95% interval]. Bold: best policy in the cell, only where "
        "its comparison resolved (Holm-adjusted p below alpha)."
    ]
    if any(c.note.startswith("too few") for c in report.cells_of(info.name)):
        notes.append(f"{FEW_MARK} too few trials for a test.")
    if info.invalid or info.pending:
        notes.append(
            f"Excluded: {info.invalid} invalid trial(s) (counted apart, replaced), "
            f"{info.pending} pending trial(s)."
        )
    if any("← scripted:" in label for label in info.labels.values()):
        notes.append(
            "'policy ← scripted:…' rows were run by a scripted test double, not the real model."
        )
    return notes


def cell_name(info: TableInfo, task: str, condition: str | None, level: str | None) -> str:
    if info.kind == "tasks":
        return task
    parts = [] if len({c.task for c in info.columns}) == 1 else [task]
    parts.append(condition or "")
    if level and level != condition:
        parts.append(level)
    return " / ".join(parts)
