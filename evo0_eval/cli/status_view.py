"""`status`: what it reads and how it prints, without typer, so that `cli.fast` can run it
in a process that never imports typer; `campaign_cmds.status` is its typer face."""

from __future__ import annotations

import json

from evo0_eval.cli.plain import Format, console, echo, safe_cell


def show_status(
    db: str | None = None,
    campaign: int | None = None,
    format: Format | str = Format.table,
    trials: bool = False,
    next_n: int | None = None,
) -> None:
    """Done, pending and invalid trials of a campaign, overall and per cell. The defaults
    are the command's (tests/cli/test_fast.py holds them to the typer signature); `format`
    comes as its name from `cli.fast`, as the enum from typer."""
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
    if Format(format) is Format.json:
        echo(json.dumps(data, indent=1))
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
        echo(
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
