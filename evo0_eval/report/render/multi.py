"""Grids for three or more policies and for sweeps: the ranking with its letters, every
pairwise comparison, and success against each swept parameter (trend and largest drop)."""

from __future__ import annotations

from evo0_eval.report.model import Report
from evo0_eval.report.model_layout import TableInfo
from evo0_eval.report.render.layout import Grid, GridCell, GridRow, cell_name, num, pct, pval

LETTERS_NOTE = (
    "Letters (Piepho 2004): policies sharing a letter are not significantly "
    "different (Holm-adjusted exact McNemar over shared initial conditions, 5%)."
)
STRENGTH_NOTE = (
    "Strength: Bradley-Terry-Davidson log-strength from per-initial-condition "
    "pairwise outcomes (a tie is both succeeding or both failing; Davidson 1970), "
    "mean 0; 95% percentile bootstrap over initial conditions."
)


def multi_grids(report: Report, info: TableInfo) -> list[Grid]:
    grids = [g for g in (ranking_grid(report, info), pairwise_grid(report, info)) if g]
    sweep = sweep_grid(report, info)
    return grids + ([sweep] if sweep else [])


def ranking_grid(report: Report, info: TableInfo) -> Grid | None:
    rows = [r for r in report.ranking if r.table == info.name]
    if not rows:
        return None
    grid = Grid(
        f"{info.name}-ranking",
        f"{info.name}: ranking over {rows[0].blocks} initial conditions",
        ("Rank", "Policy", "Strength [95% CI]", "Letters"),
        label_columns=2,
        text_columns=(3,),
    )
    for r in rows:
        grid.rows.append(
            GridRow(
                (
                    GridCell(str(r.rank)),
                    GridCell(r.label),
                    GridCell(f"{num(r.strength)} [{num(r.ci_low)}, {num(r.ci_high)}]"),
                    GridCell(r.letters),
                )
            )
        )
    grid.notes += [STRENGTH_NOTE, LETTERS_NOTE]
    return grid


def pairwise_grid(report: Report, info: TableInfo) -> Grid | None:
    rows = [r for r in report.pairwise if r.table == info.name]
    if not rows:
        return None
    grid = Grid(
        f"{info.name}-pairwise",
        f"{info.name}: all pairwise comparisons",
        ("Pair", "A only", "B only", "Ties", "p", "p (Holm)"),
        label_columns=1,
    )
    for r in rows:
        a, b = info.labels.get(r.policy_a, r.policy_a), info.labels.get(r.policy_b, r.policy_b)
        grid.rows.append(
            GridRow(
                (
                    GridCell(f"{a} vs {b}"),
                    GridCell(str(r.wins_a)),
                    GridCell(str(r.wins_b)),
                    GridCell(str(r.ties)),
                    GridCell(pval(r.p_value)),
                    GridCell(pval(r.p_adjusted), bold=r.p_adjusted < 0.05),
                )
            )
        )
    grid.notes.append(f"Exact McNemar per pair; Holm over all {len(rows)} pairs of this table.")
    return grid


def sweep_grid(report: Report, info: TableInfo) -> Grid | None:
    rows = [r for r in report.sweeps if r.table == info.name]
    if not rows:
        return None
    grid = Grid(
        f"{info.name}-sweeps",
        f"{info.name}: parameter sweeps",
        (
            "Cell",
            "Sweep",
            "Success per value",
            "Trend z",
            "Trend p",
            "Largest drop from best",
            "p (max drop)",
        ),
        label_columns=2,
        text_columns=(2, 5),
    )
    for r in rows:
        per = ", ".join(f"{p.label}: {p.k}/{p.n}" for p in r.points)
        drop = (
            f"{pct(r.largest_drop)} ({r.best} → {r.drop_at})" if r.largest_drop is not None else "–"
        )
        grid.rows.append(
            GridRow(
                (
                    GridCell(cell_name(info, r.task, r.condition, r.level)),
                    GridCell(f"{r.policy} {r.parameter}"),
                    GridCell(per),
                    GridCell(num(r.trend_z)),
                    GridCell(pval(r.trend_p)),
                    GridCell(drop),
                    GridCell(
                        pval(r.drop_p_holm), bold=r.drop_p_holm is not None and r.drop_p_holm < 0.05
                    ),
                )
            )
        )
    grid.notes.append(
        f"Trend: {rows[0].trend_test} with the values as scores (positions for "
        "checkpoints). Drop: best minus worst rate, exact permutation p of that maximum "
        "given the total successes (the choice of the best is accounted for)."
    )
    return grid
