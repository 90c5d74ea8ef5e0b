"""LaTeX `booktabs` tables shaped like the paper's Table I and II, in a compilable document.

Task tables: `l` + one `c` per task + the Average; condition tables: `llrr…` with the
condition as a bold heading row and levels indented, base on its own `\\multicolumn` row.
"""

from __future__ import annotations

from evo0_eval.report.model import Report
from evo0_eval.report.render.escape import latex
from evo0_eval.report.render.layout import Grid, GridCell
from evo0_eval.report.render.sections import provenance_grid, sections, summary_lines

PREAMBLE = r"""\documentclass{article}
\usepackage[T1]{fontenc}
\usepackage[utf8]{inputenc}
\usepackage{booktabs}
\usepackage{graphicx}
\usepackage[margin=2cm,landscape]{geometry}
\begin{document}
"""


def _cell(c: GridCell, details: bool = True) -> str:
    text = latex(c.text)
    if c.bold and c.text:
        text = rf"\textbf{{{text}}}"
    if details and c.counts:
        text += f" ({latex(c.counts)})"
    if details and c.ci:
        text += rf" {{\scriptsize {latex(c.ci)}}}"
    return text


def _tabular(grid: Grid, align: str) -> list[str]:
    width = len(grid.header)
    lines = [
        rf"\begin{{tabular}}{{{align}}}",
        r"\toprule",
        " & ".join(rf"\textbf{{{latex(h)}}}" if h else "" for h in grid.header) + r" \\",
        r"\midrule",
    ]
    for i, row in enumerate(grid.rows):
        if row.rule_above and i > 0:
            lines.append(r"\midrule")
        if row.heading:
            lines.append(
                rf"\multicolumn{{{width}}}{{l}}{{\textbf{{{latex(row.cells[0].text)}}}}} \\"
            )
            continue
        cells = [_cell(c) for c in row.cells] + [""] * (width - len(row.cells))
        if grid.label_columns == 2 and row.cells[0].text and not row.cells[1].text:
            cells = [rf"\multicolumn{{2}}{{l}}{{\textbf{{{cells[0]}}}}}"] + cells[2:]
        lines.append(" & ".join(cells) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    return lines


def table_latex(grid: Grid, caption: str, label: str, align: str | None = None) -> str:
    width = len(grid.header)
    if align is None:
        align = "".join("l" if grid.is_text(i) else "r" for i in range(width))
    notes = " ".join(latex(n) for n in grid.notes)
    body = [
        r"\begin{table}[ht]",
        r"\centering",
        r"\resizebox{\linewidth}{!}{%",
        *_tabular(grid, align),
        "}",
        rf"\caption{{\textbf{{{latex(caption)}}} {notes}}}",
        rf"\label{{tab:{_label(label)}}}",
        r"\end{table}",
        "",
    ]
    return "\n".join(body)


def _label(text: str) -> str:
    return "".join(ch if ch.isalnum() else "-" for ch in text)


def _comment(line: str) -> str:
    """One LaTeX comment line: no newline can end the comment early."""
    from evo0_eval.report.render.escape import controls

    return "% " + " ".join(controls(line).split())


def render_latex(report: Report, standalone: bool = True) -> str:
    summary = ["% Summary (evo0-eval):", *(_comment(x) for x in summary_lines(report))]
    parts = ["\n".join(summary) + "\n"] if report.summary else []
    parts += [PREAMBLE] if standalone else []
    if report.empty:
        parts.append(
            r"\noindent\textbf{No scored trials:} this report has nothing to compare yet."
            "\n\n"
        )
    parts.extend(latex(n) + "\n\n" for n in report.notes)
    for sec in sections(report):
        info = sec.info
        align = "l" + "c" * len(info.columns) + "c" if info.kind == "tasks" else None
        parts.append(table_latex(sec.main, info.title, info.name, align))
        parts.append(
            table_latex(sec.comparisons, sec.comparisons.title, f"{info.name}-comparisons")
        )
        if sec.reference is not None:
            parts.append(table_latex(sec.reference, sec.reference.title, f"{info.name}-reference"))
        if sec.deviations is not None:
            parts.append(
                table_latex(sec.deviations, sec.deviations.title, f"{info.name}-deviations", "ll")
            )
        if sec.tags is not None:
            parts.append(table_latex(sec.tags, sec.tags.title, f"{info.name}-tags"))
    prov = provenance_grid(report)
    parts.append(table_latex(prov, prov.title, "provenance"))
    if standalone:
        parts.append("\\end{document}\n")
    return "\n".join(parts)
