"""Options shared by several commands, so every verb spells them the same way."""

from __future__ import annotations

from typing import Annotated

import typer

DbOption = Annotated[
    str | None,
    typer.Option("--db", help="Database path or SQLAlchemy URL (default: trials.db, or $EVO0_EVAL_DB)."),
]
CampaignOption = Annotated[
    int | None, typer.Option("--campaign", help="Campaign id (default: the latest).")
]


def console():
    """A rich console; when piped, wide enough that tables are not truncated to 80 columns."""
    import sys

    from rich.console import Console

    return Console() if sys.stdout.isatty() else Console(width=200)
