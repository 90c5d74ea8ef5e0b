"""The "duration" grid beside each table's success grid (every renderer draws it as one of
the section's extra grids): report.durations' rows for that table."""

from __future__ import annotations

from evo0_eval.report.model import Report
from evo0_eval.report.model_layout import TableInfo
from evo0_eval.report.render.layout import Grid, GridCell, GridRow, cell_name, num

HEADER = (
    "Cell",
    "Policy",
    "Trials",
    "Duration s (median)",
    "IQR s",
    "Calls per trial (median)",
    "Latency p50 ms",
    "Latency p95 ms",
    "Clamps (trials)",
)


def duration_grids(report: Report, info: TableInfo) -> list[Grid]:
    """[] when no scored trial of the table has a record."""
    rows = [r for r in getattr(report, "durations", []) if r.table == info.name]
    if not rows:
        return []
    grid = Grid(f"{info.name}-duration", f"{info.name}: duration", HEADER, label_columns=2)
    for r in rows:
        s = r.summary
        iqr = (
            "–"
            if s.duration_q1_s is None
            else f"{num(s.duration_q1_s, 2)}–{num(s.duration_q3_s, 2)}"
        )
        clamps = "–" if s.clamps_total is None else f"{s.clamps_total} ({s.clamped_trials})"
        grid.rows.append(
            GridRow(
                (
                    GridCell(cell_name(info, r.task, r.condition, r.level)),
                    GridCell(r.label),
                    GridCell(str(s.trials)),
                    GridCell(num(s.duration_median_s, 2)),
                    GridCell(iqr),
                    GridCell(num(s.calls_median, 0)),
                    GridCell(num(s.p50_median_ms, 2)),
                    GridCell(num(s.p95_median_ms, 2)),
                    GridCell(clamps),
                )
            )
        )
    grid.notes.append(
        "Over each cell's scored trials. Duration: the rollout as the router saw it (first "
        "call to last reply), the simulated time in sim, else the operator's timing. "
        "Latency: the median over trials of each trial's p50 and p95. Clamps: chunks the "
        "safety limits clamped (trials with any)."
    )
    return [grid]
