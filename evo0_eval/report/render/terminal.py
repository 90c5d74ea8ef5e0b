"""Terminal report with rich tables. User text goes in as `rich.text.Text` (through `text`),
so markup in a note or a name (`[bold]…`, `[link=…]`, `[/]`) is shown literally, never
interpreted, and control characters are made visible first (no raw ESC/OSC reaches the
terminal)."""

from __future__ import annotations

from typing import Any

from evo0_eval.report.model import Report
from evo0_eval.report.render.escape import controls
from evo0_eval.report.render.layout import Grid
from evo0_eval.report.render.sections import provenance_grid, sections, summary_lines


def text(value: object, style: str = "") -> Any:
    """Literal terminal text: a Rich `Text` (markup is never parsed), controls visible."""
    from rich.text import Text

    return Text(controls(value), style=style)


def grid_table(grid: Grid) -> Any:
    from rich.table import Table

    table = Table(title=text(grid.title), title_justify="left", show_lines=False)
    for i, h in enumerate(grid.header):
        table.add_column(text(h), justify="left" if grid.is_text(i) else "right")
    for row in grid.rows:
        if row.rule_above and table.rows:
            table.add_section()
        if row.heading:
            table.add_row(text(row.cells[0].text, style="bold"))
            continue
        cells = []
        for c in row.cells:
            t = text(c.text, style="bold" if c.bold else "")
            if c.counts:
                t.append(controls(f" ({c.counts})"), style="dim" if not c.bold else "")
            if c.ci:
                t.append(controls(f"\n{c.ci}"), style="dim")
            cells.append(t)
        table.add_row(*cells)
    return table


def render_terminal(report: Report, console: Any) -> None:
    if report.empty:
        console.print(
            text("No scored trials: this report has nothing to compare yet.", style="bold yellow")
        )
    if report.summary:
        console.rule(text("Summary", style="bold"))
        for line in summary_lines(report):
            console.print(text(line, style="bold" if "primary" in line.split(":")[0] else ""))
        console.print()
    for n in report.notes:
        console.print(text(n, style="yellow"))
    for sec in sections(report):
        console.rule(text(sec.info.name, style="bold"))
        for grid in (
            sec.main,
            sec.comparisons,
            sec.reference,
            *sec.extra,
            sec.deviations,
            sec.tags,
        ):
            if grid is None:
                continue
            console.print(grid_table(grid))
            for n in grid.notes:
                console.print(text(n, style="dim"))
            console.print()
    prov = provenance_grid(report)
    console.print(grid_table(prov))
    for n in prov.notes:
        console.print(text(n, style="dim"))
