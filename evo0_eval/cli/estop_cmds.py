"""estop: stop the robot of a campaign from any shell (the router, in its own process,
forwards no action from its next call on), resume it, or show whether it is stopped. The
workflow is `evo0_eval.service.safety`'s; this only parses and prints (docs/safety.md)."""

from __future__ import annotations

from typing import Annotated

import typer

from evo0_eval.cli.options import DbOption
from evo0_eval.errors import UserError


def estop(
    campaign: Annotated[int, typer.Option("--campaign", help="Campaign whose robot to stop.")],
    reason: Annotated[
        str | None, typer.Option("--reason", help="Why the robot is stopped (stored).")
    ] = None,
    resume: Annotated[
        bool,
        typer.Option("--resume", help="Lift the stop: the next trial may start again."),
    ] = False,
    show: Annotated[
        bool, typer.Option("--status", help="Say whether the robot is stopped, then exit.")
    ] = False,
    operator: Annotated[
        str | None, typer.Option("--operator", help="Who stops or resumes (default: login).")
    ] = None,
    db: DbOption = None,
) -> None:
    """Stop the campaign's robot now (the running trial is marked invalid), or --resume it."""
    from evo0_eval.cli.options import login_name, operator_name
    from evo0_eval.service import safety
    from evo0_eval.store.schema.db import open_store

    if sum((resume, show, reason is not None)) != 1:
        raise UserError("give exactly one of --reason TEXT, --resume or --status", location="estop")
    who = operator_name(operator) if operator is not None else login_name()
    with open_store(db, create=False) as store:
        if show:
            held = safety.stop_in_force(store, campaign)
            typer.echo(
                f"campaign {campaign}: the robot runs"
                if held is None
                else f"campaign {campaign}: the robot is stopped since {held.at:%Y-%m-%d %H:%M:%S} "
                f"UTC by {held.who} ({held.source}): {held.reason}"
            )
            return
        if resume:
            done = safety.resume(store, campaign, who)
            typer.echo(
                f"campaign {campaign}: the robot was not stopped; nothing recorded"
                if done.reason is None
                else f"campaign {campaign}: resumed (the stop was: {done.reason}); the next "
                "trial may start"
            )
            return
        got = safety.estop(store, campaign, reason or "", who, "cli")
    if got.already:
        typer.echo(f"campaign {campaign}: the robot is already stopped ({got.reason})")
        return
    running = (
        f"trial {got.trial} is marked invalid at the operator's next step"
        if got.trial is not None
        else "no trial was running"
    )
    typer.echo(
        f"campaign {campaign}: robot stopped ({got.reason}); the router forwards no action; "
        f"{running}. {safety.resume_hint(campaign).capitalize()}."
    )


def register(app: typer.Typer) -> None:
    app.command()(estop)
