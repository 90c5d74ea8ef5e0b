"""The one boundary every `evo0-eval` command runs behind, typer's or not (`cli.entry`,
`cli.main`): a user's mistake or a database failure is one line, never a traceback."""

from __future__ import annotations

import sys
from collections.abc import Callable

from evo0_eval.errors import UserError


def guarded(command: Callable[[], None]) -> None:
    """Run the command; a user's mistake or a database failure is one line and exit 1, an
    interrupt outside a command one line and exit 130: never a traceback."""
    try:
        command()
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
