"""Output helpers of the commands that also run without typer (`cli.fast`): importing typer
imports its click and pydantic, a large part of a short command's start-up, so what these
commands print goes through these helpers instead of typer's."""

from __future__ import annotations

import re
import sys
from enum import Enum
from typing import Any

# click's own pattern (typer's click.echo strips what it matches when not on a terminal)
_ANSI = re.compile(r"\033\[[;?0-9]*[a-zA-Z]")


class Format(str, Enum):
    """`--format` of `status` and `campaigns`."""

    table = "table"
    json = "json"


def echo(text: str, err: bool = False) -> None:
    """`typer.echo(text, err=err)` for text: one line, ANSI styles removed when the stream
    is not a terminal, flushed; so both ways to run a command print the same bytes."""
    stream = sys.stderr if err else sys.stdout
    out = text + "\n"
    if not _isatty(stream):
        out = _ANSI.sub("", out)
    stream.write(out)
    stream.flush()


def _isatty(stream: Any) -> bool:
    try:
        return bool(stream.isatty())
    except Exception:  # noqa: BLE001 - click's rule: a stream that cannot say is no terminal
        return False


def console():
    """A rich console; when piped, wide enough that tables are not truncated to 80 columns."""
    from rich.console import Console

    return Console() if sys.stdout.isatty() else Console(width=200)


def safe_cell(text: object):
    """Protocol or database text as a Rich cell: never parsed as markup (`[/]`, `[link=...]`),
    control characters shown as escapes instead of reaching the terminal."""
    from rich.text import Text

    from evo0_eval.textsafe import visible

    return Text(visible("" if text is None else text))
