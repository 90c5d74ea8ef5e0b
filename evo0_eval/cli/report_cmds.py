"""report, reference show, export, import, regress: thin commands over `evo0_eval.report`,
`evo0_eval.regress` and the store's report queries (`store.reads.queries`)."""

from __future__ import annotations

import os
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from enum import Enum
from pathlib import Path
from typing import Annotated

import typer

from evo0_eval.cli.options import AllowIncludeOutsideOption, DbOption
from evo0_eval.errors import UserError
from evo0_eval.report.render.formats import format_names

CampaignsOption = Annotated[
    list[int] | None,
    typer.Option(
        "--campaign",
        help="Campaign id; repeat for several (default: the latest campaign of each protocol).",
    ),
]
OutDirOption = Annotated[
    str | None,
    typer.Option(
        "--out",
        help="Folder for report files (default: reports/); '-' prints "
        "md, latex, html or json to stdout.",
    ),
]
DatasetOption = Annotated[
    str | None,
    typer.Option(
        "--dataset",
        help="Write the recorded episodes as a dataset instead: lerobot (LeRobot v3.0) into DIR.",
    ),
]
EpisodesDirOption = Annotated[
    Path, typer.Option("--episodes-dir", help="With --dataset: where run --record kept episodes.")
]
AllowBlindedOption = Annotated[
    bool,
    typer.Option(
        "--allow-blinded",
        help="With --dataset: export a blinded, unfinished campaign by code only (no policy column).",
    ),
]
SeedOption = Annotated[int, typer.Option("--seed", help="Seed of the bootstrap resampling.")]


class ExportFormat(str, Enum):
    csv = "csv"
    jsonl = "jsonl"


FormatOption = Annotated[
    str,
    typer.Option("--format", help=f"Output format: {', '.join(format_names())}."),
]


def report(
    db: DbOption = None,
    campaign: CampaignsOption = None,
    baseline: Annotated[
        str | None,
        typer.Option(help="Policy to compare against (default: the protocol's baseline)."),
    ] = None,
    format: FormatOption = "table",
    out: OutDirOption = None,
    reference: Annotated[
        str | None, typer.Option(help="Published results to check against, e.g. evo0-paper.")
    ] = None,
    seed: SeedOption = 0,
    margin: Annotated[
        float | None,
        typer.Option(
            help="Exploratory: also say what the reproduction check (--reference) would find "
            "at this equivalence margin, in rate points (a labelled note; the verdicts use the "
            "protocol's analysis.equivalence_margin)."
        ),
    ] = None,
    sim_twin: Annotated[
        int | None,
        typer.Option(
            "--sim-twin",
            help="Campaign id of the sim twin (same cells and initial conditions): also report "
            "sim-assisted (PPI++) intervals and effective real trials, labelled exploratory.",
            show_default=False,
        ),
    ] = None,
) -> None:
    """Tables, statistics and plots of recorded campaigns (terminal, md, latex, html, csv, json)."""
    from evo0_eval.cli.report_view import run_report

    run_report(db, campaign, baseline, format, out, reference, seed, margin, sim_twin)


def reference_show(
    name: Annotated[str, typer.Argument(help="Reference name (e.g. evo0-paper) or a .yaml file.")],
    format: FormatOption = "table",
    out: OutDirOption = None,
    seed: SeedOption = 0,
) -> None:
    """Published results with this tool's statistics (Wilson, Boschloo, Holm, pooled CMH)."""
    import numpy as np

    from evo0_eval.cli.report_view import emit, load_reference
    from evo0_eval.report.render.output import prepare_out
    from evo0_eval.report.tables.reference_report import reference_report

    folder = prepare_out(out, format)
    emit(reference_report(load_reference(name), rng=np.random.default_rng(seed)), format, folder)


def export(
    directory: Annotated[
        Path | None,
        typer.Argument(help="With --dataset: the dataset folder to write.", show_default=False),
    ] = None,
    db: DbOption = None,
    campaign: CampaignsOption = None,
    format: Annotated[
        ExportFormat, typer.Option("--format", help="csv or jsonl.")
    ] = ExportFormat.csv,
    out: Annotated[
        Path | None, typer.Option("--out", help="File to write (default or '-': stdout).")
    ] = None,
    dataset: DatasetOption = None,
    episodes_dir: EpisodesDirOption = Path("reports/episodes"),
    allow_blinded: AllowBlindedOption = False,
) -> None:
    """One row per trial: cell, initial condition, policy, code, status, score, tags, notes,
    operator and times (what `import` reads back). A blinded, unfinished campaign is exported
    by code only: its policy and binding columns are empty and policy names in free text are
    masked, until it finishes or is unblinded (`evo0-eval unblind`)."""
    from evo0_eval.blinding import blinded_rows
    from evo0_eval.store.reads.queries import campaigns
    from evo0_eval.store.schema.db import open_store
    from evo0_eval.transfer import exporter

    if dataset is not None or directory is not None:
        from evo0_eval.cli.dataset_cmds import export_dataset

        export_dataset(db, campaign, dataset, directory, episodes_dir, allow_blinded)
        return
    if out is not None and str(out) == "-":
        out = None
    target = _open_target(out)
    write = exporter.write_csv if format is ExportFormat.csv else exporter.write_jsonl
    try:
        with open_store(db, create=False) as store, store.session() as s:
            ids = [c.id for c in campaigns(s, campaign)]
            rows, hidden = blinded_rows(s, ids, exporter.trial_rows(s, ids))
            for cid in hidden:
                typer.echo(
                    f"campaign {cid} is blinded and unfinished: exported by code only "
                    f"(no policy) until it finishes or `evo0-eval unblind {cid}`",
                    err=True,
                )
            count = write(rows, target[0] if target else sys.stdout)
    except BaseException:
        if target:
            target[0].close()
            os.unlink(target[1])
        raise
    if target:  # a target exists only for an `out`
        target[0].close()
        os.replace(target[1], out)  # type: ignore[arg-type]  # out: given
        typer.echo(f"wrote {count} trials to {out}", err=True)


def _open_target(out: Path | None):
    """(file, temp path) next to `out`, renamed into place at the end; checked up front."""
    if out is None:
        return None

    try:
        fd, tmp = tempfile.mkstemp(
            dir=out.parent if str(out.parent) else ".", prefix=f".{out.name}.", suffix=".tmp"
        )
    except OSError as exc:
        raise UserError(f"cannot write there: {exc.strerror or exc}", f"--out {out}") from None
    return os.fdopen(fd, "w", encoding="utf-8", newline=""), tmp


def import_(
    file: Annotated[
        Path,
        typer.Argument(
            help="CSV or JSON Lines file of trials (columns as `export` writes them).",
            show_default=False,
        ),
    ],
    protocol: Annotated[
        Path,
        typer.Option(
            "--protocol", help="Protocol YAML the trials were run under.", show_default=False
        ),
    ],
    db: DbOption = None,
    allow_include_outside: AllowIncludeOutsideOption = False,
) -> None:
    """Load trials recorded elsewhere into a NEW campaign; all rows are checked first and any
    bad row (FILE:LINE: message) means nothing is imported."""
    from evo0_eval.cli.protocol_cmds import load_checked
    from evo0_eval.textsafe import one_line
    from evo0_eval.transfer.loading import import_file

    loaded = load_checked(protocol, allow_include_outside=allow_include_outside, planned=False)
    with _no_cycle_collection():
        done = import_file(db, loaded, file)
        camp = done.campaign
        typer.echo(
            f"imported {done.trials} trials into campaign {camp.id} "
            f"({one_line(camp.protocol_name)} v{one_line(camp.protocol_version)}); "
            f"{one_line(file)}: {done.source.summary()}"
        )


@contextmanager
def _no_cycle_collection() -> Iterator[None]:
    """A million imported rows are millions of short-lived lists, tuples and ints, none in
    a cycle: the cycle collector would walk them again and again, for a multiple of the
    check's own time (docs/performance.md)."""
    import gc

    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()


def regress(
    baseline: Annotated[
        int,
        typer.Option("--baseline", help="Campaign id of the known-good run.", show_default=False),
    ],
    candidate: Annotated[
        int, typer.Option("--candidate", help="Campaign id to check.", show_default=False)
    ],
    alpha: Annotated[float, typer.Option(help="Family-wise error rate (Holm).")] = 0.05,
    strict: Annotated[
        bool, typer.Option("--strict", help="Also exit 1 when a planned cell could not be tested.")
    ] = False,
    db: DbOption = None,
) -> None:
    """Exit 1 if any cell dropped significantly from BASELINE to CANDIDATE (one-sided exact
    test on success rates, one-sided Brunner-Munzel on ring scores, Holm-adjusted), 0 if not,
    2 on a usage error (same campaign twice, unknown campaign, no cells in common)."""
    from evo0_eval.regress.check import RegressUsage
    from evo0_eval.regress.check import regress as run_regress
    from evo0_eval.regress.render import print_regress
    from evo0_eval.store.reads.queries import ReportQueries
    from evo0_eval.store.schema.db import open_store

    try:
        with open_store(db, create=False) as store, store.session() as s:
            result = run_regress(ReportQueries(s), baseline, candidate, alpha)
            from evo0_eval.blinding import require_revealed

            require_revealed(s, [baseline, candidate], location="regress")
    except RegressUsage as exc:
        sys.stderr.write(f"evo0-eval: error: {exc}\n")
        raise typer.Exit(2) from None
    print_regress(result, sys.stdout, strict=strict)
    code = result.exit_code(strict)
    if code:
        raise typer.Exit(code)


def register(app: typer.Typer) -> None:
    app.command("report")(report)
    ref = typer.Typer(
        help="Published reference results, such as the Evo-0 paper's tables.", no_args_is_help=True
    )
    ref.command("show")(reference_show)
    app.add_typer(ref, name="reference")
    app.command("export")(export)
    app.command("import")(import_)
    app.command("regress")(regress)
