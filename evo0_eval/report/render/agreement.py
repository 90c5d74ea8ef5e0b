"""The rater agreement grids of a table (`report.agreement`'s rows): kappa per rater and
scale with its interval, then the trials the two raters scored differently. Every renderer
draws them through `sections.Section.extra`."""

from __future__ import annotations

from evo0_eval.report.model import Report
from evo0_eval.report.model_layout import TableInfo
from evo0_eval.report.render.layout import Grid, GridCell, GridRow, num, pct


def agreement_grids(report: Report, info: TableInfo) -> list[Grid]:
    rows = [r for r in report.agreement if r.table == info.name]
    if not rows:
        return []
    grid = Grid(
        f"{info.name}-agreement",
        f"{info.name}: rater agreement (operator vs second rater)",
        ("Rater", "Scale", "Metric", "Trials", "Same score", "Kappa"),
        label_columns=3,
    )
    for r in rows:
        kappa = "undefined" if r.kappa is None else num(r.kappa)
        ci = "" if r.ci_low is None else f"[{num(r.ci_low)}, {num(r.ci_high)}]"
        grid.rows.append(
            GridRow(
                (
                    GridCell(r.rater),
                    GridCell(r.scale),
                    GridCell(
                        r.metric + (" (quadratic weights)" if r.weights == "quadratic" else "")
                    ),
                    GridCell(str(r.n)),
                    GridCell(pct(r.agreement)),
                    GridCell(kappa, ci=ci),
                )
            )
        )
        if r.undefined:
            grid.notes.append(f"{r.rater}, {r.scale}, {r.metric}: kappa undefined ({r.undefined}).")
        if r.stale:
            grid.notes.append(
                f"{r.rater}, {r.scale}: {r.stale} review(s) were typed before the operator's "
                "score was amended; compared with the amended score."
            )
    levels = sorted({f"{100 * r.confidence:g}%" for r in rows})
    grid.notes.append(
        "Cohen's kappa (statsmodels), quadratic-weighted for ring scores, with asymptotic "
        f"{' / '.join(levels)} intervals; 1 = full agreement, 0 = what chance gives."
    )
    return [grid, *disagreement_grid(report, info)]


def disagreement_grid(report: Report, info: TableInfo) -> list[Grid]:
    rows = [d for d in report.disagreements if d.table == info.name]
    if not rows:
        return []
    grid = Grid(
        f"{info.name}-disagreements",
        f"{info.name}: trials the raters scored differently",
        ("Trial", "Cell", "Rater", "Operator's score", "Rater's score"),
        label_columns=5,
    )
    for d in rows:
        where = "/".join(
            [d.task, *([d.condition] if d.condition else [])]
            + ([d.level] if d.level and d.level != d.condition else [])
        )
        grid.rows.append(
            GridRow(
                (
                    GridCell(str(d.trial)),
                    GridCell(where),
                    GridCell(d.rater),
                    GridCell(f"{d.first} ({d.operator or 'operator'})"),
                    GridCell(d.second + (" (operator's score amended since)" if d.stale else "")),
                )
            )
        )
    return [grid]
