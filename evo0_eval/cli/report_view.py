"""`report`: what it reads, computes and writes, without typer, so that `cli.fast` can run
it in a process that never imports typer; `report_cmds.report` is its typer face, and
`reference show` writes through `emit` too."""

from __future__ import annotations

import sys
from pathlib import Path

from evo0_eval.cli.plain import echo
from evo0_eval.errors import UserError


class StatisticsPreload:
    """Imports scipy (a second or more) on a thread while SQLite scans the
    trials: the sqlite3 module releases the GIL during a query, so the two overlap. Owned by
    the command (the edge), started and joined here; the report code itself starts nothing."""

    def __enter__(self) -> StatisticsPreload:
        import threading

        self._thread = threading.Thread(target=self._load, name="preload-statistics", daemon=True)
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._thread.join()

    @staticmethod
    def _load() -> None:
        import scipy.integrate
        import scipy.stats  # noqa: F401


def emit(report, fmt: str, folder: Path | None) -> None:
    """Write the report in `fmt` (to `folder`, or stdout) and name each file written."""
    from evo0_eval.report.render.output import write_report

    for path in write_report(report, fmt, folder, sys.stdout):
        if path.suffix not in (".png", ".svg"):
            echo(f"wrote {path}", err=folder is None)


def load_reference(name: str):
    """A published reference by name or .yaml file (`--reference`, `reference show`)."""
    from evo0_eval.report.tables.reference import load_reference as load

    return load(name)


def run_report(
    db: str | None = None,
    campaign: list[int] | None = None,
    baseline: str | None = None,
    format: str = "table",
    out: str | None = None,
    reference: str | None = None,
    seed: int = 0,
    margin: float | None = None,
    sim_twin: int | None = None,
) -> None:
    """`report` with the command's defaults (tests/cli/test_fast.py holds them to the typer
    signature)."""
    import numpy as np

    from evo0_eval.blinding import hidden_message, latest_revealed, left_out_message
    from evo0_eval.report.collect import collect_report
    from evo0_eval.report.render.formats import report_format
    from evo0_eval.report.render.output import prepare_out
    from evo0_eval.store.reads.queries import ReportQueries
    from evo0_eval.store.schema.db import open_store

    if margin is not None and not 0 < margin < 1:
        raise UserError(
            f"the margin is a rate difference between 0 and 1, not {margin}", location="--margin"
        )
    folder = prepare_out(out, format)
    ref = load_reference(reference) if reference else None
    with open_store(db, create=False) as store, store.session() as s, StatisticsPreload():
        source = ReportQueries(s)
        shown, left = ([], []) if campaign else latest_revealed(s)
        if left and not shown:  # nothing else to report: the one-line refusal
            raise UserError(hidden_message(left[-1]), location="report")
        if left:  # by default the hidden campaigns are left out and named, never reported
            echo(left_out_message(left), err=True)
        chosen = source.campaigns(campaign or shown or None)  # collect_report refuses hidden
        result = collect_report(
            source,
            chosen,
            baseline=baseline,
            rng=np.random.default_rng(seed),
            with_artifacts=report_format(format).artifacts,
        )
        from evo0_eval.report.sim_twin import attach_sim_twin, wanted

        if wanted(chosen, sim_twin):
            result = attach_sim_twin(result, source, chosen, sim_twin)
    if ref is not None:
        from evo0_eval.report.tables.reference_report import attach_reference

        result = attach_reference(result, ref, exploratory_margin=margin)
    emit(result, format, folder)
