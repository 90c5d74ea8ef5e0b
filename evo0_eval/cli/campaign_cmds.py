"""status, campaigns, amend: look at campaigns and correct recorded outcomes."""

from __future__ import annotations

import json
from typing import Annotated

import typer

from evo0_eval.cli.options import CampaignOption, DbOption, operator_name
from evo0_eval.cli.plain import Format, console, safe_cell
from evo0_eval.errors import UserError
from evo0_eval.textsafe import one_line


def status(
    db: DbOption = None,
    campaign: CampaignOption = None,
    format: Annotated[Format, typer.Option("--format", help="table or json.")] = Format.table,
    trials: Annotated[
        bool,
        typer.Option("--trials", help="List every trial with its id (the number `amend` takes)."),
    ] = False,
    next_n: Annotated[
        int | None,
        typer.Option(
            "--next", min=1, help="Show the next N pending trials (codes only while blinded)."
        ),
    ] = None,
) -> None:
    """Done, pending and invalid trials of a campaign, overall and per cell."""
    from evo0_eval.cli.status_view import show_status

    show_status(db, campaign, format, trials, next_n)


def campaigns(
    db: DbOption = None,
    format: Annotated[Format, typer.Option("--format", help="table or json.")] = Format.table,
) -> None:
    """List every campaign in the database."""
    from evo0_eval.store.reads.summary import campaign_list
    from evo0_eval.store.schema.db import open_store

    with open_store(db, create=False) as store, store.session() as s:
        rows = campaign_list(s)
    if format is Format.json:
        typer.echo(json.dumps(rows, indent=1))
        return
    from rich.table import Table

    table = Table(
        "id",
        "protocol",
        "version",
        "seed",
        "backend",
        "created (UTC)",
        "done",
        "pending",
        "invalid",
        "sha256",
    )
    for r in rows:
        table.add_row(
            *map(
                safe_cell,
                (
                    r["id"],
                    r["protocol"],
                    r["version"],
                    r["seed"],
                    r["backend"],
                    r["created_at"][:19],
                    r["done"],
                    r["pending"],
                    r["invalid"],
                    r["sha256"][:12],
                ),
            )
        )
    console().print(table)


def amend(
    trial: Annotated[
        int, typer.Argument(help="Trial id (see `status --trials`).", show_default=False)
    ],
    reason: Annotated[str, typer.Option(help="Why the outcome changes (kept in the audit).")],
    score: Annotated[
        str | None,
        typer.Option(help="New score: y|n, a ring 0..max, or stages y,n,... (default: keep it)."),
    ] = None,
    tags: Annotated[
        str | None, typer.Option(help="New failure tags, comma separated ('none' clears them).")
    ] = None,
    notes: Annotated[str | None, typer.Option(help="New notes.")] = None,
    operator: Annotated[str, typer.Option(help="Who amends.")] = "coordinator",
    db: DbOption = None,
) -> None:
    """Record a corrected outcome (score, tags and/or notes) for a scored trial; the old
    version stays in the audit. Prints the outcome before and after."""
    from evo0_eval.service import coordinator
    from evo0_eval.store.schema.db import open_store

    if not reason.strip():  # before the database is opened
        raise UserError("a reason is required", location="--reason")
    with open_store(db, create=False) as store:
        done = coordinator.amend(
            store,
            trial,
            reason,
            operator_name(operator),
            score=score,
            tags=tags,
            notes=notes,
        )
    typer.echo(f"Trial {done.trial}: {one_line(done.before)} -> {one_line(done.after)}")
    typer.echo(f"outcome version {done.version} recorded ({one_line(reason.strip())}).")
    if done.video:
        typer.echo(f"Video: {one_line(done.video)}")
    for line in done.lines:  # a decision the amended outcomes no longer reach is withdrawn
        typer.echo(line)


def unblind(
    campaign: Annotated[int, typer.Argument(help="Campaign id.", show_default=False)],
    reason: Annotated[
        str,
        typer.Option(
            help="Why the policies are revealed before the end "
            "(kept in the audit, flagged in the report)."
        ),
    ] = "",
    operator: Annotated[
        str | None, typer.Option(help="Who unblinds (default: login name).")
    ] = None,
    db: DbOption = None,
) -> None:
    """Reveal a blinded campaign's policies before it finishes: records an `unblind` event
    (who, when, why) and prints the campaign's secret; `plan --campaign --reveal`, `status`,
    `report` and `export` then show them."""
    from evo0_eval.service import coordinator
    from evo0_eval.store.schema.db import open_store

    who = operator_name(operator, default=_login())  # checked before anything is read
    with open_store(db, create=False) as store:
        done = coordinator.unblind(store, campaign, who, reason)
    if done.already is not None:
        typer.echo(f"Campaign {done.campaign} {done.already}: its policies are already shown.")
        return
    typer.echo(
        f"Campaign {done.campaign} unblinded by {one_line(who)} at "
        f"{done.at:%Y-%m-%d %H:%M:%S} UTC with {done.pending} trials pending"
        + (f" ({one_line(reason.strip())})." if reason.strip() else ".")
    )
    if done.secret:
        typer.echo(
            f"Its secret (codes and policy order): {one_line(done.secret)}; "
            f"`evo0-eval plan --campaign {done.campaign} --reveal` shows the order and "
            f"checks that the secret rebuilds it."
        )


def _login() -> str:
    import getpass

    try:
        return getpass.getuser()
    except Exception:  # noqa: BLE001 - no login name: a neutral one
        return "coordinator"


def register(app: typer.Typer) -> None:
    app.command()(status)
    app.command()(campaigns)
    app.command()(amend)
    app.command()(unblind)
