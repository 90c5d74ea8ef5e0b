"""The parsing and output every `stats` command shares: numbers read as text (so a bad value
is one `error: --flag: ...` line and exit 1 rather than click's usage block) and the
table/JSON output."""

from __future__ import annotations

import json
import math
from enum import Enum
from typing import Annotated, Any, NoReturn

import typer

from evo0_eval.errors import UserError


class StatsFormat(str, Enum):
    table = "table"
    json = "json"


FormatOpt = Annotated[StatsFormat, typer.Option("--format", help="Output format.")]
AlphaOpt = Annotated[
    str, typer.Option("--alpha", metavar="A", help="Significance level (two-sided).")
]
PowerOpt = Annotated[str, typer.Option("--power", metavar="P", help="Target power.")]


def fail(location: str, message: str) -> NoReturn:
    raise UserError(message, location)


def number(location: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        fail(location, f"not a number: {text!r}")
    if not math.isfinite(value):
        fail(location, f"not a finite number: {text!r}")
    return value


def unit(location: str, text: str, *, open_ends: bool = False) -> float:
    """A probability; alpha and power must lie strictly inside (0, 1)."""
    value = number(location, text)
    if open_ends and not 0 < value < 1:
        fail(location, "must be strictly between 0 and 1")
    if not 0 <= value <= 1:
        fail(location, "must be between 0 and 1")
    return value


def count(location: str, text: str, *, minimum: int = 0) -> int:
    try:
        value = int(text)
    except ValueError:
        fail(location, f"not a whole number: {text!r}")
    if value < minimum:
        fail(location, f"must be at least {minimum}")
    return value


def fraction(location: str, text: str) -> tuple[int, int]:
    """`K/N`: K successes out of N trials."""
    parts = text.split("/")
    if len(parts) != 2:
        fail(location, f"expected K/N such as 10/15, got {text!r}")
    k = count(location, parts[0].strip())
    n = count(location, parts[1].strip())
    if n < 1:
        fail(location, f"{text}: N must be at least 1")
    if k > n:
        fail(location, f"{text}: more successes than trials")
    return k, n


def emit(fmt: StatsFormat, headline: str, fields: dict[str, Any]) -> None:
    """JSON: the fields, nan as null. Table: a headline, then one aligned `key  value` line each."""
    clean = {k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in fields.items()}
    if fmt is StatsFormat.json:
        typer.echo(json.dumps(clean, indent=2))
        return
    typer.echo(headline)
    width = max(len(k) for k in clean)
    for key, value in clean.items():
        shown = "-" if value is None else (f"{value:.4g}" if isinstance(value, float) else value)
        typer.echo(f"  {key:<{width}}  {shown}")


def pct(x: float | None) -> str:
    return "none" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.1f}%"
