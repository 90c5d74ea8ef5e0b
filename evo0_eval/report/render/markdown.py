"""Markdown report: GitHub-flavoured tables, best value in bold, every user string escaped."""

from __future__ import annotations

from evo0_eval.report.model import Report
from evo0_eval.report.render.escape import md
from evo0_eval.report.render.layout import Grid, GridCell
from evo0_eval.report.render.sections import provenance_grid, sections, summary_lines


def _cell(c: GridCell) -> str:
    text = f"**{md(c.text)}**" if c.bold and c.text else md(c.text)
    extra = " ".join(md(x) for x in (f"({c.counts})" if c.counts else "", c.ci) if x)
    return f"{text} {extra}".strip()


def grid_md(grid: Grid) -> list[str]:
    width = len(grid.header)
    lines = [
        "| " + " | ".join(md(h) for h in grid.header) + " |",
        "|" + "|".join(":---" if grid.is_text(i) else "---:" for i in range(width)) + "|",
    ]
    for row in grid.rows:
        cells = [_cell(c) for c in row.cells]
        if row.heading:
            cells = [f"**{cells[0]}**"]
        cells += [""] * (width - len(cells))
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    lines.extend(f"- {md(n)}" for n in grid.notes)
    return lines


def render_markdown(report: Report, plots: dict[str, list[str]] | None = None) -> str:
    """`plots` maps a table name to image paths (relative to the Markdown file)."""
    out = ["# evo0-eval report", ""]
    if report.empty:
        out += ["> **No scored trials**: this report has nothing to compare yet.", ""]
    if report.summary:
        out += ["## Summary", ""] + [f"- {md(line)}" for line in summary_lines(report)] + [""]
    out.extend(f"> {md(n)}" for n in report.notes)
    if report.notes:
        out.append("")
    for sec in sections(report):
        info = sec.info
        out += [f"## {md(info.name)}", "", f"*{md(info.title)}*", ""]
        out += grid_md(sec.main) + [""]
        out += [f"### Comparisons vs {md(info.labels.get(info.baseline, info.baseline))}", ""]
        out += grid_md(sec.comparisons) + [""]
        if sec.reference is not None:
            out += [f"### {md(sec.reference.title)}", ""] + grid_md(sec.reference) + [""]
        for grid in sec.extra:
            out += [f"### {md(grid.title)}", ""] + grid_md(grid) + [""]
        if sec.deviations is not None:
            out += ["### Deviations from the plan", ""] + grid_md(sec.deviations) + [""]
        if sec.tags is not None:
            out += ["### Failure tags", ""] + grid_md(sec.tags) + [""]
        for path in (plots or {}).get(info.name, []):
            out += [f"![{md(path)}]({path})", ""]
    out += ["## Provenance", ""] + grid_md(provenance_grid(report))
    return "\n".join(out).rstrip() + "\n"
