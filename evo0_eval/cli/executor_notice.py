"""Announced executors. A protocol's `executor:` (perhaps from an included file) runs a command
for every trial, so `validate` prints it in full with where it came from, and `run` prints it
and asks once per campaign before the first trial may start it: the confirmation is an audit
event (store/writes/confirmations.py), `--yes` gives it without a prompt, and input that is not a
terminal without `--yes` is refused before anything is written or run. A command typed with
`run --executor` is the operator's own: it is printed, not asked about."""

from __future__ import annotations

import shlex
import sys
from collections.abc import Callable
from typing import TYPE_CHECKING

import typer

from evo0_eval.errors import UserError
from evo0_eval.textsafe import one_line

if TYPE_CHECKING:
    from evo0_eval.protocol.loader import LoadedProtocol

Record = Callable[[object, int], None]  # (the run's store, the campaign id)


def command_line(command: list[str]) -> str:
    """The command as a shell would need it typed, escaped for the terminal."""
    return one_line(shlex.join(command))


def source(loaded: LoadedProtocol) -> str:
    """FILE:LINE:COL of the executor's command, saying so when it is an included file."""
    where = loaded.locate(("executor", "command"))
    file = where.rsplit(":", 2)[0]
    if file == str(loaded.path):
        return one_line(where)
    return one_line(f"{where}, a file included by {loaded.path}")


def announcement(loaded: LoadedProtocol) -> str | None:
    """`validate`'s line for a protocol with an executor (None without one)."""
    spec = loaded.protocol.executor
    if spec is None:
        return None
    return (
        f"executor: {command_line(spec.command)} (from {source(loaded)}); it runs for "
        f"every trial, and `run` asks to confirm it once per campaign"
    )


def gate(
    db: str | None, loaded: LoadedProtocol, *, new: bool, seed: int | None, yes: bool, operator: str
) -> Record | None:
    """Before any write: print the protocol's executor and make sure someone confirmed it for
    the campaign this run will use. Returns what records the confirmation once the campaign
    exists (None when it was confirmed before)."""
    spec = loaded.protocol.executor
    assert spec is not None
    command, where = list(spec.command), source(loaded)
    earlier = _earlier(db, loaded, new=new, seed=seed, command=command)
    if earlier is not None:
        typer.echo(
            f"Executor (confirmed by {one_line(earlier.operator)} at "
            f"{earlier.at:%Y-%m-%d %H:%M} UTC): {command_line(command)}"
        )
        return None
    typer.echo(
        f"This protocol runs an executor for every trial:\n  {command_line(command)}\n"
        f"  from {where}"
    )
    if yes:
        how = "--yes"
    elif not _terminal():
        raise UserError(
            "the protocol's executor is not confirmed for this campaign; run at a "
            "terminal to confirm it, or pass --yes (nothing was run)",
            location=where,
        )
    else:
        answer = input("Run this command for every trial of the campaign? [y/N] ")
        if answer.strip().lower() not in ("y", "yes"):
            raise UserError("executor not confirmed: nothing was run", location=where)
        how = "prompt"

    def record(store, campaign_id: int) -> None:
        from evo0_eval.store.writes.confirmations import record_confirmation

        with store.session() as s:
            record_confirmation(s, campaign_id, operator, command, where, how)

    return record


def _terminal() -> bool:
    """Whether a person can answer: scripted input (a pipe, a file) cannot confirm."""
    return sys.stdin.isatty()


def _earlier(
    db: str | None, loaded: LoadedProtocol, *, new: bool, seed: int | None, command: list[str]
):
    """The confirmation event of the campaign `run` would resume, if any (no database yet,
    or a new campaign: none)."""
    from evo0_eval.store.schema.db import open_store
    from evo0_eval.store.writes import lifecycle
    from evo0_eval.store.writes.confirmations import confirmation

    if new:
        return None
    try:
        store = open_store(db, create=False)
    except UserError:
        return None  # no database yet (any other problem is reported when run opens it)
    try:
        with store.session() as s:
            camp, _ = lifecycle.campaign_for_run(s, loaded, seed=seed, new=False)
            return None if camp is None else confirmation(s, camp.id, command)
    finally:
        store.close()
