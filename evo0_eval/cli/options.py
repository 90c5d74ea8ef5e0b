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
