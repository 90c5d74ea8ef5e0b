"""Writing a report in one format: files under an output folder (default `reports/`), or
stdout for the single-file formats with `--out -`. The folder is checked before any work.
What each format writes is its entry in `report.render.formats`."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import IO, TYPE_CHECKING

from evo0_eval.errors import UserError
from evo0_eval.report.render.formats import report_format

if TYPE_CHECKING:
    from evo0_eval.report.model import Report

DEFAULT_OUT = "reports"


def prepare_out(out: str | None, fmt: str) -> Path | None:
    """The output folder, created and proven writable; None for stdout."""
    spec = report_format(fmt)
    if out == "-":
        if not spec.prints:
            raise UserError(f"--format {fmt} writes several files; give a folder", "--out -")
        return None
    if out is None and spec.terminal:
        return None
    folder = Path(out or DEFAULT_OUT)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".evo0-write-test-"):
            pass
    except OSError as exc:
        raise UserError(f"cannot write there: {exc.strerror or exc}", f"--out {folder}") from None
    return folder


def write_report(
    report: Report,
    fmt: str,
    folder: Path | None,
    stdout: IO[str],
    stem: str = "report",
    plots: bool = True,
) -> list[Path]:
    """Render `report` as `fmt`; returns the files written (empty for stdout)."""
    return report_format(fmt).write(report, folder, stdout, stem, plots)
