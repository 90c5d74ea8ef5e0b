"""status, campaigns, amend: look at campaigns and correct recorded outcomes."""

from __future__ import annotations

import json
from enum import Enum
from typing import Annotated

import typer

from evo0_eval.cli.options import CampaignOption, DbOption, console, safe_cell


class Format(str, Enum):
    table = "table"
    json = "json"


def status(db: DbOption = None, campaign: CampaignOption = None,
           format: Annotated[Format, typer.Option("--format", help="table or json.")] = Format.table) -> None:
    """Done, pending and invalid trials of a campaign, overall and per cell."""
    from evo0_eval.store.db import open_store
    from evo0_eval.store.summary import campaign_status

    store = open_store(db, create=False)
    with store.session() as s:
        data = campaign_status(s, campaign)
    if format is Format.json:
        typer.echo(json.dumps(data, indent=1))
        return
    from rich.table import Table

    table = Table("task", "condition", "level", "done", "planned", "pending", "invalid",
                  title=safe_cell(f"campaign {data['campaign']} · {data['protocol']} v{data['version']}"))
    for c in data["cells"]:
        table.add_row(*map(safe_cell, (c["task"], c["condition"], c["level"],
                                       c["done"], c["planned"], c["pending"], c["invalid"])),
                      style="yellow" if c["incomplete"] and data["finished"] else "")
    table.add_row(*map(safe_cell, ("all", "", "", data["done"], data["planned"], data["pending"],
                                   data["invalid"])), style="bold")
    console().print(table)
    if data["finished"] and data["incomplete_cells"]:
        typer.echo(f"incomplete: {data['incomplete_cells']} cell(s) have fewer scored trials "
                   "than planned (e.g. a partial import)")


def campaigns(db: DbOption = None,
              format: Annotated[Format, typer.Option("--format", help="table or json.")] = Format.table) -> None:
    """List every campaign in the database."""
    from evo0_eval.store.db import open_store
    from evo0_eval.store.summary import campaign_list

    store = open_store(db, create=False)
    with store.session() as s:
        rows = campaign_list(s)
    if format is Format.json:
        typer.echo(json.dumps(rows, indent=1))
        return
    from rich.table import Table

    table = Table("id", "protocol", "version", "seed", "backend", "created (UTC)", "done",
                  "pending", "invalid", "sha256")
    for r in rows:
        table.add_row(*map(safe_cell, (r["id"], r["protocol"], r["version"], r["seed"], r["backend"],
                                       r["created_at"][:19], r["done"], r["pending"], r["invalid"],
                                       r["sha256"][:12])))
    console().print(table)


def amend(
    trial: Annotated[int, typer.Argument(help="Trial id (see `export` or `status`).", show_default=False)],
    score: Annotated[str, typer.Option(help="New score: y|n, a ring 0..max, or stages y,n,...")],
    reason: Annotated[str, typer.Option(help="Why the score changes (kept in the audit).")],
    tags: Annotated[str | None, typer.Option(help="New failure tags, comma separated.")] = None,
    notes: Annotated[str | None, typer.Option(help="New notes.")] = None,
    operator: Annotated[str, typer.Option(help="Who amends.")] = "coordinator",
    db: DbOption = None,
) -> None:
    """Record a corrected outcome for a scored trial; the old version stays in the audit."""
    from evo0_eval.errors import UserError
    from evo0_eval.protocol.schema import CellKey
    from evo0_eval.scoring import Outcome, parse_score_text, parse_tags
    from evo0_eval.store import repo
    from evo0_eval.store.db import open_store

    if not reason.strip():
        raise UserError("a reason is required", location="--reason")
    store = open_store(db, create=False)
    with store.session() as s:
        t = repo.get_trial(s, trial)
        protocol = repo.campaign_protocol(t.campaign)
        cell = protocol.cell(CellKey.of(t))
        fields = _parsed(lambda: parse_score_text(cell.score, score), "--score")
        tag_tuple = _parsed(lambda: parse_tags(list(protocol.failure_tags), tags), "--tags") if tags else ()
        new = Outcome(success=fields.success, score=fields.score, stages=fields.stages,
                      tags=tag_tuple, notes=notes or "")
        row = repo.amend(s, t, new, reason.strip(), operator)
        typer.echo(f"Trial {t.id}: outcome version {row.version} recorded ({reason.strip()}).")


def _parsed(parse, option: str):
    """Run a scoring parser; its ScoreError becomes a one-line error naming the option."""
    from evo0_eval.errors import UserError
    from evo0_eval.scoring import ScoreError

    try:
        return parse()
    except ScoreError as exc:
        raise UserError(str(exc), location=option) from None


def register(app: typer.Typer) -> None:
    app.command()(status)
    app.command()(campaigns)
    app.command()(amend)
