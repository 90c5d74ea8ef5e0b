"""Options shared by several commands, so every verb spells them the same way."""

from __future__ import annotations

from typing import Annotated

import typer

from evo0_eval.errors import UserError

DbOption = Annotated[
    str | None,
    typer.Option(
        "--db", help="Database path or SQLAlchemy URL (default: trials.db, or $EVO0_EVAL_DB)."
    ),
]
CampaignOption = Annotated[
    int | None, typer.Option("--campaign", help="Campaign id (default: the latest).")
]

AllowIncludeOutsideOption = Annotated[
    bool,
    typer.Option(
        "--allow-include-outside",
        help="Let include: read files outside the protocol's directory tree.",
    ),
]
StationOption = Annotated[
    str | None,
    typer.Option(
        "--station",
        help="Run as station NAME beside other stations: claim one cell at a time (docs/operator.md: Several stations).",
    ),
]
TasksOption = Annotated[
    str | None,
    typer.Option(
        "--tasks", help="With --station: claim only cells of these tasks (comma separated)."
    ),
]


def login_name(default: str = "operator") -> str:
    """Who runs the command, for the records: the login name, or `default` where the
    environment has none (a container without a passwd entry)."""
    import getpass

    try:
        return getpass.getuser()
    except Exception:  # noqa: BLE001  getuser raises whatever its last look-up raised
        return default


MAX_NAME = 64  # the width of every name column (operator, station)


def operator_name(given: str | None, option: str = "--operator", default: str = "operator") -> str:
    """Who records, checked where the name enters: one line of 1 to MAX_NAME printable
    characters (the column's width). A newline or an escape sequence in a name would forge
    lines in exports, logs and terminals, so it is refused here rather than stored; the
    login name (the default) is held to the same rule."""
    from evo0_eval.textsafe import excerpt

    name = (login_name(default) if given is None else given).strip()
    if not name or len(name) > MAX_NAME or not name.isprintable():
        source = "the login name" if given is None else "an operator name"
        raise UserError(
            f"{source} must be 1 to {MAX_NAME} printable characters on one line, "
            f"without control characters (got {excerpt(name)})",
            location=option,
        )
    return name


def station_tasks(station: str | None, tasks: str | None, protocol) -> tuple[str, ...]:
    """--tasks as a tuple of the protocol's task ids (one line for an unknown one)."""
    if tasks is None:
        return ()
    if station is None:
        raise UserError("--tasks restricts a station; add --station NAME", location="--tasks")
    names = tuple(t.strip() for t in tasks.split(",") if t.strip())
    known = [t.id for t in protocol.tasks]
    for name in names:
        if name not in known:
            raise UserError(
                f"unknown task {name!r}; protocol tasks: {', '.join(known)}", location="--tasks"
            )
    if not names:
        raise UserError("name at least one task", location="--tasks")
    return names
