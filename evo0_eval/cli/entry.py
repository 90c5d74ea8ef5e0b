"""The `evo0-eval` process entry: the cycle collector paused while the process imports, a
plain `status` or `report` line run without typer (`cli.fast`), everything else by the typer
app (`cli.main`), both behind one boundary (`cli.boundary`)."""

from __future__ import annotations

import gc
import os
import sys

from evo0_eval.cli.boundary import guarded


def main() -> None:
    """Imports allocate hundreds of thousands of objects that live as long as the process
    and are never in a garbage cycle; the collector would walk them again and again while
    they are built. So it is paused while the process starts: for a plain `status` or
    `report` line (`cli.fast`) until the command ends (they read and print, and what they
    build is freed by reference counting; the few cycles a statement leaves wait for the
    exit), for the typer app until the app is built, after which what it built is frozen
    (left out of every later collection, the long sessions' included)."""
    from evo0_eval.cli import fast

    collecting = gc.isenabled()
    gc.disable()
    try:
        call = fast.match(sys.argv[1:], os.environ)
        if call is not None:
            guarded(lambda: fast.run(call.command.body(), call.kwargs))
            return
        from evo0_eval.cli import main as full

        if collecting:
            gc.freeze()
            gc.enable()
        full.main()
    finally:
        if collecting:
            gc.enable()
