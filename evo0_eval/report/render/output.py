"""Writing a report in one format: files under an output folder (default `reports/`), or
stdout for the single-file formats with `--out -`. The folder is checked before any work."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import IO

from evo0_eval.errors import UserError
from evo0_eval.report.model import Report

FORMATS = ("table", "md", "latex", "html", "csv", "json")
SINGLE_FILE = {"md": "md", "latex": "tex", "html": "html", "json": "json"}
DEFAULT_OUT = "reports"
PLOT_DIR = "plots"


def prepare_out(out: str | None, fmt: str) -> Path | None:
    """The output folder, created and proven writable; None for stdout."""
    if out == "-":
        if fmt not in SINGLE_FILE and fmt != "table":
            raise UserError(f"--format {fmt} writes several files; give a folder", "--out -")
        return None
    if out is None and fmt == "table":
        return None
    folder = Path(out or DEFAULT_OUT)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".evo0-write-test-"):
            pass
    except OSError as exc:
        raise UserError(f"cannot write there: {exc.strerror or exc}", f"--out {folder}") from None
    return folder


def render_text(report: Report, fmt: str) -> str:
    if fmt == "json":
        from evo0_eval.report.render.data import render_json

        return render_json(report)
    if fmt == "latex":
        from evo0_eval.report.render.latex import render_latex

        return render_latex(report)
    raise ValueError(fmt)


def write_report(
    report: Report,
    fmt: str,
    folder: Path | None,
    stdout: IO[str],
    stem: str = "report",
    plots: bool = True,
) -> list[Path]:
    """Render `report` as `fmt`; returns the files written (empty for stdout)."""
    if fmt == "table":
        return _table(report, folder, stdout, stem)
    if fmt == "csv":
        from evo0_eval.report.render.data import write_csv

        return write_csv(report, folder, stem)  # type: ignore[arg-type]  # prepare_out refused stdout
    if fmt in ("md", "html"):
        return _with_plots(report, fmt, folder, stdout, stem, plots)
    text = render_text(report, fmt)
    if folder is None:
        stdout.write(text)
        return []
    path = folder / f"{stem}.{SINGLE_FILE[fmt]}"
    _atomic_write(path, text)
    return [path]


def _table(report: Report, folder: Path | None, stdout: IO[str], stem: str) -> list[Path]:
    from rich.console import Console

    from evo0_eval.report.render.terminal import render_terminal

    tty = getattr(stdout, "isatty", lambda: False)()
    console = Console(file=stdout, record=folder is not None, width=None if tty else 160)
    render_terminal(report, console)
    if folder is None:
        return []
    path = folder / f"{stem}.txt"
    _atomic_write(path, console.export_text())
    return [path]


def _with_plots(
    report: Report, fmt: str, folder: Path | None, stdout: IO[str], stem: str, plots: bool
) -> list[Path]:
    from evo0_eval.report.render import plots as plotting

    figs = plotting.figures(report) if plots else []
    written: list[Path] = []
    rel: dict[str, list[str]] = {}
    if folder is not None and figs:
        saved = plotting.save_figures(figs, folder / PLOT_DIR)
        for table, paths in saved.items():
            written.extend(paths)
            rel[table] = [f"{PLOT_DIR}/{p.name}" for p in paths if p.suffix == ".png"]
    if fmt == "md":
        from evo0_eval.report.render.markdown import render_markdown

        text = render_markdown(report, rel)
    else:
        from evo0_eval.report.render.html import render_html

        text = render_html(report, figs, out_dir=folder)
    if folder is None:
        stdout.write(text)
        return written
    path = folder / f"{stem}.{SINGLE_FILE[fmt]}"
    _atomic_write(path, text)
    return [path, *written]


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text, encoding="utf-8")
    os.replace(tmp, path)
