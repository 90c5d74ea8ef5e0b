"""status, campaigns, amend: look at campaigns and correct recorded outcomes."""

from __future__ import annotations

import json
from enum import Enum
from typing import Annotated

import typer

from evo0_eval.cli.options import CampaignOption, DbOption, console, operator_name, safe_cell
from evo0_eval.errors import UserError
from evo0_eval.textsafe import one_line


class Format(str, Enum):
    table = "table"
    json = "json"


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
    from evo0_eval import blinding
    from evo0_eval.store.reads.summary import trial_list
    from evo0_eval.store.schema.db import open_store

    with open_store(db, create=False) as store, store.session() as s:
        data = blinding.status(s, campaign)
        shown = not data["blinded"]
        if trials:
            data["trials"] = trial_list(s, data["campaign"], with_policy=shown)
        if next_n is not None:
            data["next"] = trial_list(
                s, data["campaign"], pending_only=True, limit=next_n, with_policy=shown
            )
    if format is Format.json:
        typer.echo(json.dumps(data, indent=1))
        return
    _print_status(data)


def _print_status(data: dict) -> None:
    from rich.table import Table

    out = console()
    table = Table(
        "task",
        "condition",
        "level",
        "done",
        "planned",
        "pending",
        "invalid",
        title=safe_cell(
            f"campaign {data['campaign']} · {data['protocol']} v{data['version']}"
            + (" · blinded" if data["blinded"] else "")
        ),
    )
    for c in data["cells"]:
        table.add_row(
            *map(
                safe_cell,
                (
                    c["task"],
                    c["condition"],
                    c["level"],
                    c["done"],
                    c["planned"],
                    c["pending"],
                    c["invalid"],
                ),
            ),
            style="yellow" if c["incomplete"] and data["finished"] else "",
        )
    table.add_row(
        *map(
            safe_cell,
            ("all", "", "", data["done"], data["planned"], data["pending"], data["invalid"]),
        ),
        style="bold",
    )
    out.print(table)
    if data["finished"] and data["incomplete_cells"]:
        typer.echo(
            f"incomplete: {data['incomplete_cells']} cell(s) have fewer scored trials "
            "than planned (e.g. a partial import)"
        )
    if data["stations"]:
        out.print(_station_table(data["stations"]))
    for key, title in (
        ("trials", "trials (trial = the id `amend` takes)"),
        ("next", "next trials"),
    ):
        if key in data:
            out.print(_trial_table(data[key], title) if data[key] else safe_cell(f"{title}: none"))


def _station_table(rows: list[dict]):
    from rich.table import Table

    table = Table(
        "station",
        "host",
        "task",
        "condition",
        "level",
        "pending",
        "claim expires (UTC)",
        title="stations",
    )
    for r in rows:
        c = r["cell"]
        table.add_row(
            *map(
                safe_cell,
                (
                    r["station"],
                    r["host"],
                    c["task"],
                    c["condition"],
                    c["level"],
                    r["pending"],
                    r["expires_at"],
                ),
            )
        )
    return table


def _trial_table(rows: list[dict], title: str):
    from rich.table import Table

    cols = ["trial", "task", "condition", "level", "initial", "code", "status"]
    cols += ["policy"] if "policy" in rows[0] else []
    table = Table(*cols, title=title)
    for r in rows:
        table.add_row(*(safe_cell(r[c]) for c in cols))
    return table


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
    from evo0_eval import stopping
    from evo0_eval.backends.operator import describe_outcome, stored_outcome
    from evo0_eval.protocol.schema import CellKey
    from evo0_eval.store.schema.db import open_store
    from evo0_eval.store.writes import repo

    if not reason.strip():
        raise UserError("a reason is required", location="--reason")
    if score is None and tags is None and notes is None:
        raise UserError("nothing to change: give --score, --tags and/or --notes", location="amend")
    with open_store(db, create=False) as store, store.session() as s:
        t = repo.get_trial(s, trial)
        if t.status != "done" or t.outcome is None:
            raise UserError(
                f"trial {t.id} is {t.status}; only scored trials can be amended", location="TRIAL"
            )
        protocol = repo.campaign_protocol(t.campaign)
        cell = protocol.cell(CellKey.of(t))
        before = stored_outcome(t.outcome)
        new = _amended(
            before,
            cell,
            list(protocol.failure_tags),
            score,
            tags,
            notes,
            trial=f"trial {t.id} ({'/'.join(k for k in CellKey.of(t) if k)})",
        )
        row = repo.amend(s, t, new, reason.strip(), operator_name(operator))
        after = stored_outcome(row)
        typer.echo(
            f"Trial {t.id}: {one_line(describe_outcome(cell, before))} -> "
            f"{one_line(describe_outcome(cell, after))}"
        )
        typer.echo(f"outcome version {row.version} recorded ({one_line(reason.strip())}).")
        # the cell's decision follows the amended outcomes: withdrawn if they no longer reach it
        for line in stopping.settle(
            s, t.campaign_id, protocol, operator=operator_name(operator), cell=CellKey.of(t)
        ):
            typer.echo(line)


def _amended(before, cell, allowed: list[str], score, tags, notes, trial: str):
    """The old outcome with each given option replaced, each parsed with its own error. A
    score of the wrong kind is told in terms of the trial (`trial`: its id and cell), since
    the user chose the trial, not the kind: `trial 17 (peg_in_hole) is scored binary: ...`."""
    from dataclasses import replace

    from evo0_eval.scoring import ScoreError, parse_score_text, parse_tags

    new = replace(before, extra={})
    if score is not None:
        try:
            f = parse_score_text(cell.score, score)
        except ScoreError as exc:
            kind, usage = _score_kind(cell.score)
            raise UserError(
                f"{trial} is scored {kind}: use {usage} ({exc})", location="--score"
            ) from None
        new = replace(new, success=f.success, score=f.score, stages=f.stages)
    if tags is not None:
        new = replace(
            new,
            tags=()
            if tags.strip().lower() == "none"
            else _parsed(lambda: parse_tags(allowed, tags), "--tags"),
        )
    if notes is not None:
        new = replace(new, notes=notes)
    return new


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
    from evo0_eval.blinding import is_revealed
    from evo0_eval.store.reads import blinding_rows
    from evo0_eval.store.schema.db import open_store
    from evo0_eval.store.writes import repo

    who = operator_name(operator, default=_login())  # checked before anything is read
    with open_store(db, create=False) as store, store.session() as s:
        camp = repo.get_campaign(s, campaign)
        if is_revealed(s, camp):
            why = (
                "is finished"
                if camp.finished_at is not None
                else "was already unblinded"
                if blinding_rows.unblind_event(s, camp.id)
                else "is not blinded"
            )
            typer.echo(f"Campaign {camp.id} {why}: its policies are already shown.")
            return
        event = blinding_rows.record_unblind(s, camp, who, reason.strip())
        pending = event.payload["pending"]
        typer.echo(
            f"Campaign {camp.id} unblinded by {one_line(who)} at {event.at:%Y-%m-%d %H:%M:%S} UTC "
            f"with {pending} trials pending"
            + (f" ({one_line(reason.strip())})." if reason.strip() else ".")
        )
        if camp.code_secret:
            typer.echo(
                f"Its secret (codes and policy order): {one_line(camp.code_secret)}; "
                f"`evo0-eval plan --campaign {camp.id} --reveal` shows the order and "
                f"checks that the secret rebuilds it."
            )


def _login() -> str:
    import getpass

    try:
        return getpass.getuser()
    except Exception:  # noqa: BLE001 - no login name: a neutral one
        return "coordinator"


def _score_kind(spec) -> tuple[str, str]:
    """(the kind, how `amend --score` takes it): ("binary", "--score y or --score n"), ..."""
    shape = spec.web_spec()
    if "stages" in shape:
        return (
            f"in stages ({', '.join(shape['stages'])})",
            "--score with y or n per stage, in order (e.g. --score y,n)",
        )
    if "max" in shape:
        return f"{shape['kind']} 0..{shape['max']}", f"--score 0..{shape['max']}"
    if shape["kind"] == "binary":
        return "binary", "--score y or --score n"
    return shape["kind"], "--score in its text form"


def _parsed(parse, option: str):
    """Run a scoring parser; its ScoreError becomes a one-line error naming the option."""
    from evo0_eval.scoring import ScoreError

    try:
        return parse()
    except ScoreError as exc:
        raise UserError(str(exc), location=option) from None


def register(app: typer.Typer) -> None:
    app.command()(status)
    app.command()(campaigns)
    app.command()(amend)
    app.command()(unblind)
