"""One self-contained HTML file: tables, plots (base64 data URIs), protocol summary,
provenance and links to trial videos. A Content-Security-Policy forbids every request and
script; all user text goes through `html.escape`."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any
from urllib.parse import quote, urlsplit

from evo0_eval.report.model import Report
from evo0_eval.report.render.escape import html_text as esc
from evo0_eval.report.render.layout import Grid, GridCell
from evo0_eval.report.render.sections import provenance_grid, sections, summary_lines

CSP = "default-src 'none'; img-src data:; style-src 'unsafe-inline'"
STYLE = """
body{font-family:system-ui,sans-serif;margin:2em;max-width:1400px;color:#222}
table{border-collapse:collapse;margin:.8em 0}
th,td{border-top:1px solid #ccc;border-bottom:1px solid #ccc;padding:.3em .7em;vertical-align:top}
th{background:#f3f3f3;text-align:left}
td.num{text-align:right;white-space:nowrap}
tr.heading td{font-weight:bold;background:#fafafa}
tr.rule td{border-top:2px solid #888}
.k{color:#555}.ci{color:#777;font-size:.85em}
.note{color:#555;font-size:.9em;margin:.2em 0}
.empty{background:#fff3cd;padding:.6em;border:1px solid #e0c060}
img.plot{max-width:100%;border:1px solid #ddd;margin:.4em 0}
code{background:#f3f3f3;padding:0 .2em}
"""


def _cell(c: GridCell, num: bool) -> str:
    text = f"<b>{esc(c.text)}</b>" if c.bold and c.text else esc(c.text)
    if c.counts:
        text += f' <span class="k">({esc(c.counts)})</span>'
    if c.ci:
        text += f'<br><span class="ci">{esc(c.ci)}</span>'
    return f'<td class="num">{text}</td>' if num else f"<td>{text}</td>"


def grid_html(grid: Grid) -> str:
    width = len(grid.header)
    out = [
        f'<table id="{esc(grid.name)}"><caption>{esc(grid.title)}</caption>',
        "<tr>" + "".join(f"<th>{esc(h)}</th>" for h in grid.header) + "</tr>",
    ]
    for row in grid.rows:
        if row.heading:
            cls = ' class="heading rule"' if row.rule_above else ' class="heading"'
            out.append(f'<tr{cls}><td colspan="{width}">{esc(row.cells[0].text)}</td></tr>')
            continue
        cls = ' class="rule"' if row.rule_above else ""
        cells = "".join(_cell(c, not grid.is_text(i)) for i, c in enumerate(row.cells))
        out.append(f"<tr{cls}>{cells}</tr>")
    out.append("</table>")
    out.extend(f'<p class="note">{esc(n)}</p>' for n in grid.notes)
    return "\n".join(out)


def safe_href(target: str) -> str | None:
    """A link for a stored artifact path or URL; None for schemes that could run code."""
    parts = urlsplit(target)
    if parts.scheme in ("http", "https", "file"):
        return target
    if parts.scheme and len(parts.scheme) > 1:  # javascript:, data:, ... (C: is a drive)
        return None
    return quote(target.replace("\\", "/"), safe="/:._-~")


def _protocols(report: Report) -> str:
    out = []
    for p in report.protocols:
        tasks = "".join(
            f"<li><code>{esc(t['id'])}</code> {esc(t['title'])}: “{esc(t['instruction'])}”, "
            f"{esc(t['trials'])} trials per policy, {esc(t['score'])} score</li>"
            for t in p["tasks"]
        )
        conds = "".join(
            f"<li><code>{esc(c['id'])}</code> {esc(c['title'])}"
            + (f": {esc(', '.join(c['levels']))}" if c["levels"] else "")
            + "</li>"
            for c in p["conditions"]
        )
        out.append(
            f"<h3>{esc(p['name'])} v{esc(p['version'])}</h3><p>{esc(p['description'])}</p>"
            f"<p>Baseline <code>{esc(p['policies']['baseline'])}</code>, compared "
            f"{esc(', '.join(p['policies']['compare']))}; blinding "
            f"{'on' if p['blinding'] else 'off'}; sha256 <code>{esc(p['sha256'])}</code></p>"
            f"<ul>{tasks}</ul>" + (f"<p>Conditions:</p><ul>{conds}</ul>" if conds else "")
        )
    return "\n".join(out)


def artifact_target(artifact: str, out_dir: Path | None) -> str:
    """Stored artifact paths are relative to where the run happened (the working directory);
    a link in a report written to `out_dir` must be relative to that folder. Computed here,
    per render: the report's artifact rows are never changed."""
    if out_dir is None or "://" in artifact or Path(artifact).is_absolute():
        return artifact
    return os.path.relpath(Path(artifact).resolve(), out_dir.resolve())


def _artifacts(report: Report, out_dir: Path | None) -> str:
    if not report.artifacts:
        return ""
    rows = []
    for a in report.artifacts:
        href = safe_href(artifact_target(str(a.artifact), out_dir))
        link = f'<a href="{esc(href)}">{esc(a.artifact)}</a>' if href else esc(a.artifact)
        where = " / ".join(str(x) for x in (a.task, a.condition, a.level) if x)
        rows.append(
            f"<tr><td>{esc(a.campaign)}</td><td>{esc(a.trial)}</td>"
            f"<td>{esc(where)}</td><td>{esc(a.policy)}</td>"
            f"<td>{esc(a.status)}</td><td>{link}</td></tr>"
        )
    return (
        "<h2>Trial videos</h2><table><tr><th>Campaign</th><th>Trial</th><th>Cell</th>"
        "<th>Policy</th><th>Status</th><th>Video</th></tr>" + "".join(rows) + "</table>"
    )


def render_html(
    report: Report, figures: list[tuple[str, str, Any]] | None = None, out_dir: Path | None = None
) -> str:
    """`figures`: (table, plot name, matplotlib figure), inlined as SVG data URIs; `out_dir`:
    the folder the file goes to (artifact links are made relative to it)."""
    from evo0_eval.report.render.plots import data_uri

    body = ["<h1>evo0-eval report</h1>"]
    if report.empty:
        body.append(
            '<p class="empty"><b>No scored trials</b>: this report has nothing to compare yet.</p>'
        )
    if report.summary:
        body.append(
            '<section class="summary"><h2>Summary</h2><ul>'
            + "".join(f"<li>{esc(line)}</li>" for line in summary_lines(report))
            + "</ul></section>"
        )
    body.extend(f'<p class="note">{esc(n)}</p>' for n in report.notes)
    for sec in sections(report):
        body.append(f"<section><h2>{esc(sec.info.name)}</h2>")
        body.append(grid_html(sec.main))
        body.append("<h3>Comparisons</h3>" + grid_html(sec.comparisons))
        if sec.reference is not None:
            body.append("<h3>Reproduction check</h3>" + grid_html(sec.reference))
        for grid in sec.extra:
            body.append(f"<h3>{esc(grid.title)}</h3>" + grid_html(grid))
        if sec.deviations is not None:
            body.append("<h3>Deviations from the plan</h3>" + grid_html(sec.deviations))
        if sec.tags is not None:
            body.append("<h3>Failure tags</h3>" + grid_html(sec.tags))
        for table, name, fig in figures or []:
            if table == sec.info.name:
                body.append(
                    f'<img class="plot" alt="{esc(table)} {esc(name)}" src="{data_uri(fig)}">'
                )
        body.append("</section>")
    body.append("<h2>Protocols</h2>" + _protocols(report))
    body.append("<h2>Provenance</h2>" + grid_html(provenance_grid(report)))
    body.append(_artifacts(report, out_dir))
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f'<meta http-equiv="Content-Security-Policy" content="{CSP}">'
        f"<title>evo0-eval report</title><style>{STYLE}</style></head><body>\n"
        + "\n".join(body)
        + "\n</body></html>\n"
    )
