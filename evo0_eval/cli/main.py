"""The typer app: registers the command groups (the process starts at `cli.entry`)."""

from __future__ import annotations

import typer

from evo0_eval.cli.boundary import guarded

app = typer.Typer(
    name="evo0-eval",
    help="Rigorous, repeatable evaluation of robot policies: declarative protocols, a blinded "
    "operator CLI, a durable trial store, honest statistics and a MuJoCo sim backend.",
    no_args_is_help=True,
    add_completion=True,  # --install-completion / --show-completion (bash, zsh, fish)
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)


def _register_commands() -> None:
    from evo0_eval.cli import campaign_cmds, protocol_cmds, run_cmds

    protocol_cmds.register(app)
    run_cmds.register(app)
    campaign_cmds.register(app)
    from evo0_eval.cli import report_cmds

    report_cmds.register(app)
    from evo0_eval.cli import stats_cmds

    stats_cmds.register(app)
    from evo0_eval.cli import sim_cmds

    sim_cmds.register(app)
    from evo0_eval.cli import serve_cmds

    serve_cmds.register(app)
    from evo0_eval.cli import route_cmds

    route_cmds.register(app)
    from evo0_eval.cli import agree_cmds

    agree_cmds.register(app)
    from evo0_eval.cli import check_cmds

    check_cmds.register(app)
    from evo0_eval.cli import review_cmds

    review_cmds.register(app)
    from evo0_eval.cli import estop_cmds

    estop_cmds.register(app)
    # Other command groups register here, one line each.


_register_commands()


def _version(value: bool) -> None:
    if value:
        from evo0_eval import __version__

        typer.echo(f"evo0-eval {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """Rigorous, repeatable evaluation of robot policies: declarative protocols, a blinded
    operator CLI, a durable trial store, honest statistics and a MuJoCo sim backend."""


def main() -> None:
    """The typer app behind the commands' boundary (`cli.boundary`: a UserError is one
    line); `evo0-eval` itself starts at `cli.entry.main`, which runs plain `status` and
    `report` lines without importing this module. `app` is looked up when called, so a
    test may replace it."""
    guarded(lambda: app())  # `app` looked up at the call (a test may replace it)


if __name__ == "__main__":
    main()
