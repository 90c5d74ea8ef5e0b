"""Shared fixtures: small protocols written to tmp dirs, the CLI run in process (`cli`) or in
a subprocess (`cli_process`), and the databases every store test runs on."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys
import textwrap
from contextlib import contextmanager
from pathlib import Path
from typing import NoReturn

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")  # must precede any mujoco import
os.environ.setdefault("HF_HUB_OFFLINE", "1")  # no test may reach a model hub

REPO = Path(__file__).resolve().parents[1]
PROTOCOLS = REPO / "protocols"


def needs(tool: str, reason: str) -> NoReturn:
    """A missing tool: skip on a developer's machine, but fail under CI=true, so CI can never
    pass green with images, videos, Panda, HTML or LaTeX untested."""
    message = f"{tool} unavailable: {reason}"
    if os.environ.get("CI") == "true":
        pytest.fail(f"CI=true and {message}", pytrace=False)
    pytest.skip(message, allow_module_level=True)


def requires(available: bool, tool: str, reason: str) -> pytest.MarkDecorator:
    """Decorator form of `needs`: checked at each test's setup (see pytest_runtest_setup)."""
    return pytest.mark.needs_tool(available=bool(available), tool=tool, reason=reason)


def import_or_need(module: str, reason: str = ""):
    """`pytest.importorskip` with the CI rule: a missing Python extra fails in CI."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        needs(module, reason or f"cannot import {module} ({exc})")


def installed_or_need(module: str, reason: str = "") -> None:
    """`import_or_need` for a module-level check that need not import: finding the module
    is enough there, and importing torch or distributed only to check costs every run its
    collection time (the tests import what they use)."""
    import importlib.util

    try:
        found = importlib.util.find_spec(module) is not None
    except (ImportError, ValueError) as exc:
        needs(module, reason or f"cannot find {module} ({exc})")
    if not found:
        needs(module, reason or f"{module} is not installed")


@pytest.fixture(autouse=True)
def _stores_closed():
    """Every store a test opens is closed when the test ends, whoever opened it (the test, a
    fixture, a helper, a service under test): an engine left to the garbage collector closes
    its pooled connections from `__del__`, a ResourceWarning at whichever later test happens
    to collect it. Disposing an engine only drops its pooled connections, so a store that a
    wider-scoped fixture shares opens new ones on its next use."""
    from evo0_eval.store.schema.db import Store

    opened: list[Store] = []
    original = Store.__init__

    def tracked(self, engine, label):
        original(self, engine, label)
        opened.append(self)

    Store.__init__ = tracked  # type: ignore[method-assign]  # restored below
    try:
        yield
    finally:
        Store.__init__ = original  # type: ignore[method-assign]  # the class as it was
        for store in opened:
            store.close()


def pytest_configure(config) -> None:
    config.addinivalue_line(
        "markers", "needs_tool(available, tool, reason): see tests.conftest.needs"
    )


def pytest_runtest_setup(item) -> None:
    for mark in item.iter_markers("needs_tool"):
        if not mark.kwargs["available"]:
            needs(mark.kwargs["tool"], mark.kwargs["reason"])


SMALL = """\
name: small
version: 1
seed: 7
policies: {baseline: pi0, compare: [evo0]}
failure_tags: [no_grasp, dropped]
tasks:
  - id: ring
    title: Ring task
    instruction: center it
    trials: 2
    score: {kind: rings, max: 5, labels: {5: bullseye, 0: no grasp}}
    setup: "Cylinder on sticker {initial}."
  - id: pick
    title: Pick task
    instruction: pick it
    trials: 2
    setup: "Can on sticker {initial}."
conditions:
  - {id: base, title: Base}
  - id: distractor
    title: Distractor
    tasks: [pick]
    score: {kind: stages, stages: [picked_correct, placed]}
"""


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(textwrap.dedent(text))
    return path


@pytest.fixture
def small_protocol(tmp_path: Path) -> Path:
    return write(tmp_path / "small.yaml", SMALL)


def cli_process(
    *args: str,
    input: str | None = None,
    cwd: Path | None = None,
    env: dict | None = None,
    timeout: float = 60,
) -> subprocess.CompletedProcess:
    """Run the real CLI in a subprocess (no TTY: the scripted-input contract applies): for
    tests about the process itself (signals, the entry point, stdin/stdout as file
    descriptors, what a fresh interpreter imports)."""
    full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
    return subprocess.run(
        [sys.executable, "-m", "evo0_eval", *args],
        input=input,
        capture_output=True,
        text=True,
        cwd=cwd,
        env=full_env,
        timeout=timeout,
    )


def cli(
    *args: str,
    input: str | None = None,
    cwd: Path | None = None,
    env: dict | None = None,
    timeout: float = 60,
) -> subprocess.CompletedProcess:
    """Run the CLI in this process, the way `python -m evo0_eval` runs it: through
    `evo0_eval.cli.entry.main` (so a UserError is its one line and exit 1, and a plain
    `status` or `report` line takes the typer-free path, `cli.fast`), with `input` as a
    non-TTY stdin, `env` laid over os.environ and `cwd` as the working folder. A subprocess
    costs a fresh interpreter and its imports per call; this costs the command. Everything
    the call may change in the process (environment, cwd, argv, the standard streams,
    signal handlers, GC, logging and warning state) is put back afterwards. An uncaught
    exception is printed to stderr with exit 1, as a real process would. `timeout` is
    accepted for the subprocess form's sake; pytest-timeout bounds the test."""
    del timeout
    return _in_process(args, input=input, cwd=cwd, env=env)


def _in_process(args, *, input, cwd, env) -> subprocess.CompletedProcess:
    import gc
    import logging
    import signal
    import traceback
    import warnings

    from typer.testing import CliRunner

    from evo0_eval.cli import entry

    saved_env, saved_cwd, saved_argv = dict(os.environ), os.getcwd(), sys.argv
    saved_signals = {sig: signal.getsignal(sig) for sig in (signal.SIGINT, signal.SIGTERM)}
    gc_was_on = gc.isenabled()
    root = logging.getLogger()
    saved_logging = (list(root.handlers), root.level, logging.root.manager.disable)
    code = 0
    runner = CliRunner()
    with runner.isolation(input=input, env={"PYTHONUNBUFFERED": "1", **(env or {})}) as (
        out,
        err,
        _,
    ):
        try:
            if cwd is not None:
                os.chdir(cwd)
            sys.argv = ["evo0-eval", *args]
            with warnings.catch_warnings():
                entry.main()
        except SystemExit as exc:
            code = _exit_code(exc.code)
        except BaseException:  # noqa: BLE001 - a real process prints it and exits 1
            traceback.print_exc(file=sys.stderr)
            code = 1
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            gc.unfreeze()  # what the entry froze (cli.entry) is collectable again
            with warnings.catch_warnings():  # what a real process's exit would close quietly
                warnings.simplefilter("ignore", ResourceWarning)
                gc.collect()
            os.chdir(saved_cwd)
            sys.argv = saved_argv
            os.environ.clear()
            os.environ.update(saved_env)
            for sig, handler in saved_signals.items():
                signal.signal(sig, handler)
            (gc.enable if gc_was_on else gc.disable)()
            root.handlers[:], root.level = saved_logging[0], saved_logging[1]
            logging.disable(saved_logging[2])
        stdout = out.getvalue().decode("utf-8", "replace")
        stderr = err.getvalue().decode("utf-8", "replace")
    return subprocess.CompletedProcess(["evo0-eval", *args], code, stdout, stderr)


def _exit_code(code) -> int:
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    sys.stderr.write(f"{code}\n")  # sys.exit("message"): printed, exit status 1
    return 1


# --- databases: every store, CLI and report test runs on SQLite and on a real PostgreSQL ---


@pytest.fixture(scope="session")
def pg_server():
    """A throw-away PostgreSQL server for the whole session (tests/pg.py), started on first
    use; a missing server or driver skips locally and fails under CI=true."""
    from tests.pg import start_server

    try:
        server = start_server()
    except Exception as exc:  # noqa: BLE001 - no binaries, no driver, initdb refused...
        needs("PostgreSQL", f"{type(exc).__name__}: {str(exc)[:300]}")
    yield server
    server.stop()


@pytest.fixture(params=["sqlite", "postgresql"])
def db_kind(request) -> str:
    return request.param


@pytest.fixture
def make_db_url(request, db_kind: str, tmp_path: Path):
    """A factory of fresh databases of this test's kind: `make_db_url("other")` is a second
    SQLite file beside the first, or a second PostgreSQL database."""

    def make(name: str = "t") -> str:
        if db_kind == "sqlite":
            return str(tmp_path / f"{name}.db")
        return request.getfixturevalue("pg_server").fresh_url()

    return make


@pytest.fixture
def db_url(make_db_url) -> str:
    """What a test passes as --db: a fresh SQLite file, or a fresh PostgreSQL database
    copied from the pre-migrated template (the test runs once on each)."""
    return make_db_url()


@pytest.fixture
def pg_url(pg_server) -> str:
    """A fresh PostgreSQL database, for tests that are about PostgreSQL alone."""
    return pg_server.fresh_url()


@contextmanager
def db_connect(db):
    """A raw connection to what `--db db` names (file path or URL), closed afterwards: for
    tests that check rows with SQL of their own."""
    from sqlalchemy import create_engine

    from evo0_eval.store.schema.db import resolve_url

    engine = create_engine(resolve_url(str(db))[0])
    try:
        with engine.connect() as conn:
            yield conn
    finally:
        engine.dispose()


def json_value(raw):
    """A JSON column as read with raw SQL: SQLite hands back its text, psycopg the value."""
    import json

    return json.loads(raw) if isinstance(raw, str | bytes) else raw
