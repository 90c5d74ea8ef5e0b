"""The read-only commands people run most (`status`, `report`), started without typer.

A typer app pays for typer's click and for pydantic (typer converts parameters through it)
before any command runs: most of what `status` costs above importing SQLAlchemy. So the
entry point (`cli.entry`) first asks `match` whether the command line is one of the plain
forms below: a known command followed only by its long options, each spelled in full and
given at most once (a repeatable option any number of times), each value one click takes
as it is. Such a line runs the command's typer-free body (`cli.status_view`,
`cli.report_view`) with the values click would have passed; anything else (`--help`, a
misspelt or repeated option, a value click would refuse or convert differently, shell
completion) returns None and goes to the typer app, so help, completion and every error
stay typer's own. tests/cli/test_fast.py holds the table below to the typer commands.
"""

from __future__ import annotations

import errno
import re
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from importlib import import_module
from typing import Any

_DIGITS = re.compile(r"[0-9]+")  # what int() reads exactly as click's INT does
_DECIMAL = re.compile(r"[0-9]+(\.[0-9]*)?|\.[0-9]+")  # the same for click's FLOAT


@dataclass(frozen=True)
class Option:
    """One long option: its flag, the parameter it fills, and what it takes: `str`, `int`,
    `float`, `flag` (no value) or `choice` (one of `choices`, exactly)."""

    flag: str
    param: str
    kind: str = "str"
    choices: tuple[str, ...] = ()
    minimum: int | None = None
    multiple: bool = False

    def convert(self, value: str) -> Any:
        """The value click would pass, or None where click might refuse or read it
        otherwise (then the typer app answers)."""
        if self.kind == "str":
            return value
        if self.kind == "choice":
            return value if value in self.choices else None
        if self.kind == "float":
            return float(value) if _DECIMAL.fullmatch(value) else None
        if not _DIGITS.fullmatch(value):
            return None
        number = int(value)
        return None if self.minimum is not None and number < self.minimum else number


@dataclass(frozen=True)
class Command:
    """A command's typer-free body (`module:function`) and its options."""

    target: str
    options: tuple[Option, ...]
    by_flag: dict[str, Option] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "by_flag", {o.flag: o for o in self.options})

    def body(self) -> Callable[..., None]:
        module, function = self.target.split(":")
        return getattr(import_module(module), function)


COMMANDS: Mapping[str, Command] = {
    "status": Command(
        "evo0_eval.cli.status_view:show_status",
        (
            Option("--db", "db"),
            Option("--campaign", "campaign", "int"),
            Option("--format", "format", "choice", choices=("table", "json")),
            Option("--trials", "trials", "flag"),
            Option("--next", "next_n", "int", minimum=1),
        ),
    ),
    "report": Command(
        "evo0_eval.cli.report_view:run_report",
        (
            Option("--db", "db"),
            Option("--campaign", "campaign", "int", multiple=True),
            Option("--baseline", "baseline"),
            Option("--format", "format"),
            Option("--out", "out"),
            Option("--reference", "reference"),
            Option("--seed", "seed", "int"),
            Option("--margin", "margin", "float"),
            Option("--sim-twin", "sim_twin", "int"),
        ),
    ),
}


@dataclass(frozen=True)
class Call:
    """A matched command line: the command and the keyword arguments of its body."""

    command: Command
    kwargs: dict[str, Any]


def match(argv: Sequence[str], environ: Mapping[str, str]) -> Call | None:
    """The command line as a call of a typer-free body, or None for the typer app."""
    if not argv or argv[0] not in COMMANDS or _completing(environ):
        return None
    command = COMMANDS[argv[0]]
    kwargs: dict[str, Any] = {}
    rest = iter(argv[1:])
    for token in rest:
        name, eq, value = token.partition("=")
        option = command.by_flag.get(name) if token.startswith("--") else None
        if option is None:
            return None
        if option.kind == "flag":
            if eq:
                return None
            converted: Any = True
        else:
            given = value if eq else next(rest, None)
            converted = None if given is None else option.convert(given)
            if converted is None:
                return None
        if option.multiple:
            kwargs.setdefault(option.param, []).append(converted)
        elif option.param in kwargs:
            return None
        else:
            kwargs[option.param] = converted
    return Call(command, kwargs)


def _completing(environ: Mapping[str, str]) -> bool:
    """A shell asking for completions (`_EVO0_EVAL_COMPLETE` and the like): typer's job."""
    return any(k.startswith("_") and k.endswith("_COMPLETE") for k in environ)


def run(body: Callable[..., None], kwargs: dict[str, Any]) -> None:
    """Call the body the way typer's standalone mode calls a command: an interrupt exits
    130, an end of input prints `Aborted!` (exit 1), a closed pipe exits 1 quietly."""
    try:
        body(**kwargs)
    except KeyboardInterrupt:
        sys.exit(130)
    except EOFError:
        sys.stderr.write("\nAborted!\n")
        sys.exit(1)
    except OSError as exc:
        if exc.errno != errno.EPIPE:
            raise
        sys.stdout = _Pacified(sys.stdout)
        sys.stderr = _Pacified(sys.stderr)
        sys.exit(1)


class _Pacified:
    """click's PacifyFlushWrapper: a stream whose reader went away flushes without a
    second BrokenPipeError at exit."""

    def __init__(self, stream: Any) -> None:
        self._stream = stream

    def flush(self) -> None:
        try:
            self._stream.flush()
        except OSError as exc:
            if exc.errno != errno.EPIPE:
                raise

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)
