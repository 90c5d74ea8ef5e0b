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

AllowIncludeOutsideOption = Annotated[
    bool,
    typer.Option("--allow-include-outside",
                 help="Let include: read files outside the protocol's directory tree."),
]


def console():
    """A rich console; when piped, wide enough that tables are not truncated to 80 columns."""
    import sys

    from rich.console import Console

    return Console() if sys.stdout.isatty() else Console(width=200)


def safe_cell(text: object):
    """Protocol or database text as a Rich cell: never parsed as markup (`[/]`, `[link=...]`),
    control characters shown as escapes instead of reaching the terminal."""
    from rich.text import Text

    from evo0_eval.textsafe import visible

    return Text(visible("" if text is None else text))
