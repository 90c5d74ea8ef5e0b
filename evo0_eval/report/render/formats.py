"""The report formats, one registry by name: what `report --format` and `reference show
--format` accept, and for each what it writes (one file with its suffix, or several), whether
`--out -` can print it, and whether it embeds artifact links.

Adding a format is one `register(ReportFormat(...))` here with a writer that imports its
renderer inside (so listing the formats for the CLI's help loads no renderer). The CLI, the
output folder's checks and `write_report` ask the format, never its name.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, TYPE_CHECKING

from evo0_eval.errors import UserError
from evo0_eval.textsafe import excerpt

if TYPE_CHECKING:
    from evo0_eval.report.model import Report

PLOT_DIR = "plots"

# (report, folder or None for stdout, stdout, file stem, with plots) -> the files written
Writer = Callable[["Report", "Path | None", IO[str], str, bool], list[Path]]


@dataclass(frozen=True)
class ReportFormat:
    """One output format. `suffix` is the single file's (None: several files, so `--out -`
    is refused); `terminal` formats print to stdout unless given a folder; `artifacts` asks
    the report for artifact links to embed."""

    name: str
    write: Writer
    suffix: str | None = None
    terminal: bool = False
    artifacts: bool = False

    @property
    def prints(self) -> bool:
        """Whether `--out -` can print it (one text, no folder of files)."""
        return self.terminal or self.suffix is not None


_FORMATS: dict[str, ReportFormat] = {}


def register(fmt: ReportFormat) -> ReportFormat:
    if fmt.name in _FORMATS:
        raise ValueError(f"report format {fmt.name!r} is already registered")
    _FORMATS[fmt.name] = fmt
    return fmt


def format_names() -> tuple[str, ...]:
    return tuple(_FORMATS)


def report_format(name: str, location: str = "--format") -> ReportFormat:
    """The format called `name`; an unknown name is one line with a did-you-mean and the
    known formats."""
    try:
        return _FORMATS[name]
    except (KeyError, TypeError):
        from evo0_eval.suggest import did_you_mean

        hint = did_you_mean(name, list(_FORMATS))
        raise UserError(
            f"unknown report format {excerpt(str(name))}{hint}; known: {', '.join(_FORMATS)}",
            location,
        ) from None


def atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)


def _text_out(text: str, fmt: ReportFormat, folder: Path | None, out: IO[str], stem: str):
    if folder is None:
        out.write(text)
        return []
    path = folder / f"{stem}.{fmt.suffix}"
    atomic_write(path, text)
    return [path]


def _write_table(
    report: Report, folder: Path | None, out: IO[str], stem: str, plots: bool
) -> list[Path]:
    from rich.console import Console

    from evo0_eval.report.render.terminal import render_terminal

    tty = getattr(out, "isatty", lambda: False)()
    console = Console(file=out, record=folder is not None, width=None if tty else 160)
    render_terminal(report, console)
    if folder is None:
        return []
    path = folder / f"{stem}.txt"
    atomic_write(path, console.export_text())
    return [path]


def _figures(report: Report, folder: Path | None, plots: bool):
    """The report's figures and, when there is a folder, the files saved for them."""
    from evo0_eval.report.render import plots as plotting

    figs = plotting.figures(report) if plots else []
    written: list[Path] = []
    rel: dict[str, list[str]] = {}
    if folder is not None and figs:
        saved = plotting.save_figures(figs, folder / PLOT_DIR)
        for table, paths in saved.items():
            written.extend(paths)
            rel[table] = [f"{PLOT_DIR}/{p.name}" for p in paths if p.suffix == ".png"]
    return figs, rel, written


def _write_md(
    report: Report, folder: Path | None, out: IO[str], stem: str, plots: bool
) -> list[Path]:
    from evo0_eval.report.render.markdown import render_markdown

    _, rel, written = _figures(report, folder, plots)
    return [*_text_out(render_markdown(report, rel), MD, folder, out, stem), *written]


def _write_html(
    report: Report, folder: Path | None, out: IO[str], stem: str, plots: bool
) -> list[Path]:
    from evo0_eval.report.render.html import render_html

    figs, _, written = _figures(report, folder, plots)
    text = render_html(report, figs, out_dir=folder)
    return [*_text_out(text, HTML, folder, out, stem), *written]


def _write_latex(
    report: Report, folder: Path | None, out: IO[str], stem: str, plots: bool
) -> list[Path]:
    from evo0_eval.report.render.latex import render_latex

    return _text_out(render_latex(report), LATEX, folder, out, stem)


def _write_csv(
    report: Report, folder: Path | None, out: IO[str], stem: str, plots: bool
) -> list[Path]:
    from evo0_eval.report.render.data import write_csv

    assert folder is not None, "prepare_out refuses --out - for several files"
    return write_csv(report, folder, stem)


def _write_json(
    report: Report, folder: Path | None, out: IO[str], stem: str, plots: bool
) -> list[Path]:
    from evo0_eval.report.render.data import render_json

    return _text_out(render_json(report), JSON, folder, out, stem)


TABLE = register(ReportFormat("table", _write_table, terminal=True))
MD = register(ReportFormat("md", _write_md, suffix="md"))
LATEX = register(ReportFormat("latex", _write_latex, suffix="tex"))
HTML = register(ReportFormat("html", _write_html, suffix="html", artifacts=True))
CSV = register(ReportFormat("csv", _write_csv))
JSON = register(ReportFormat("json", _write_json, suffix="json"))
