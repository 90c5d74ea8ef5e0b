"""The `evo0-eval` entry point: registers command groups and turns UserError into one line."""

from __future__ import annotations

import sys

import typer

from evo0_eval.errors import UserError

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
    try:
        app()
    except UserError as exc:
        from evo0_eval.textsafe import visible

        # Messages quote protocol and database text: never raw control sequences.
        sys.stderr.write(f"evo0-eval: error: {visible(exc)}\n")
        sys.exit(1)
    except KeyboardInterrupt:
        sys.stderr.write("evo0-eval: interrupted; nothing partial was saved\n")
        sys.exit(130)
    except Exception as exc:
        line = _db_failure_line(exc)
        if line is None:
            raise
        sys.stderr.write(f"evo0-eval: error: {line}\n")
        sys.exit(1)


def _db_failure_line(exc: Exception) -> str | None:
    """Last resort for a DB failure raised outside a store session (open_store and
    Store.session already convert theirs, with the database's name): one line, no SQL."""
    if "sqlalchemy" not in sys.modules:
        return None
    from evo0_eval.store.schema.db_errors import describe, is_db_failure

    return f"database: {describe(exc)}" if is_db_failure(exc) else None


if __name__ == "__main__":
    main()
