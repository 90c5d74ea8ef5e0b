"""The databases here are SQLite files on purpose: these tests are about the file (read-only,
full disk, not a database, another application's file); PostgreSQL's are in test_postgres.py.

Every DB failure a user can meet is one line `evo0-eval: error: LOCATION: message`, exit 1,
no SQL and no traceback, and nothing half-written: bad URLs, missing drivers, read-only files
and folders, a full disk, files that are not ours."""

from __future__ import annotations

import importlib.util
import os
import sqlite3
import subprocess
import sys

import pytest
from sqlalchemy import event, func, select

from evo0_eval.errors import UserError
from evo0_eval.protocol import load_protocol
from evo0_eval.store.reads import blinding_rows
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import lifecycle
from tests.conftest import REPO, SMALL, cli, write

READERS = (("status",), ("campaigns",), ("report",), ("export",))


def assert_one_line(r: subprocess.CompletedProcess, *fragments: str) -> str:
    err = r.stderr.strip()
    assert r.returncode == 1, (r.returncode, r.stdout, r.stderr)
    assert len(err.splitlines()) == 1 and err.startswith("evo0-eval: error: "), err
    assert "Traceback" not in r.stdout + r.stderr and "[SQL" not in err
    for fragment in fragments:
        assert fragment in err, err
    return err


@pytest.fixture
def populated(tmp_path, small_protocol):
    """A DB with one campaign of 12 pending trials, closed (no -wal/-shm left)."""
    db = tmp_path / "t.db"
    store = open_store(str(db))
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(small_protocol))
        blinding_rows.record_unblind(s, camp, "coordinator", "reports read it")  # report shows it
    store.close()
    return db


def trial_count(db) -> int:
    with sqlite3.connect(db) as conn:
        return conn.execute("SELECT count(*) FROM trials").fetchone()[0]


@pytest.mark.parametrize(
    "url, fragments",
    [
        ("nosuch://x", ("nosuch://x: unknown database kind 'nosuch'",)),
        ("://x", ("not a database URL or file path",)),
        (
            "postgresql+psycopg2://ann:s3cret@localhost/evals",
            (
                "driver 'psycopg2' is not installed",
                "install the driver: pip install psycopg2-binary",
            ),
        ),
    ],
)
@pytest.mark.slow
def test_bad_urls_and_missing_drivers(url, fragments):
    if "psycopg2" in url and importlib.util.find_spec("psycopg2") is not None:
        pytest.skip("psycopg2 is installed here: no missing driver to report")
    for cmd in READERS:
        err = assert_one_line(cli(*cmd, "--db", url), *fragments)
        assert "s3cret" not in err  # a password in the URL is never echoed


@pytest.mark.slow
def test_not_a_database_file(tmp_path):
    junk = tmp_path / "notes.txt"
    junk.write_text("not sqlite at all\n" * 100)
    for cmd in READERS:
        assert_one_line(cli(*cmd, "--db", str(junk)), "notes.txt: not a SQLite database file")


@pytest.mark.slow
def test_read_only_database_reads_but_refuses_writes(populated, small_protocol):
    url = f"sqlite:///file:{populated}?mode=ro&uri=true"
    for cmd in READERS:
        r = cli(*cmd, "--db", url)
        assert r.returncode == 0, r.stderr
    r = cli("run", str(small_protocol), "--db", url, "--operator", "ann", input="\n")
    assert_one_line(r, "the database is read-only")
    assert trial_count(populated) == 12


def _ro_bind(src, dst) -> bool:
    dst.mkdir()
    if os.geteuid() != 0:
        return False
    ok = (
        subprocess.run(["mount", "--bind", str(src), str(dst)], capture_output=True).returncode == 0
    )
    if (
        ok
        and subprocess.run(
            ["mount", "-o", "remount,bind,ro", str(dst)], capture_output=True
        ).returncode
        != 0
    ):
        subprocess.run(["umount", str(dst)], capture_output=True)
        ok = False
    return ok


@pytest.mark.slow
def test_database_in_a_read_only_folder(populated, small_protocol, tmp_path):
    """Permissions do not bind root, so the folder is made read-only by a read-only bind
    mount (or chmod when not root)."""
    mnt = tmp_path / "ro"
    if _ro_bind(populated.parent, mnt):
        cleanup = ["umount", str(mnt)]
    elif os.geteuid() != 0:
        mnt.rmdir()
        mnt = populated.parent
        os.chmod(mnt, 0o555)
        cleanup = ["chmod", "755", str(mnt)]
    else:
        pytest.skip("root without mount(8) rights: no way to make a folder read-only here")
    try:
        db = str(mnt / "t.db")
        for cmd in READERS:
            assert_one_line(cli(*cmd, "--db", db), "its folder must be writable")
        r = cli("run", str(small_protocol), "--db", db, "--operator", "ann", input="\n")
        assert_one_line(r, "its folder must be writable")
    finally:
        subprocess.run(cleanup, check=True)
    assert trial_count(populated) == 12


# A child CLI whose SQLite connections may not grow the file: SQLite's answer is the one of a
# full disk (SQLITE_FULL), without filling a real disk.
FULL_DISK_CLI = """
import sys
from sqlalchemy import event
from sqlalchemy.pool import Pool
@event.listens_for(Pool, "connect")
def cap(dbapi_conn, _record):
    dbapi_conn.execute("PRAGMA max_page_count=1")
sys.argv = ["evo0-eval", *sys.argv[1:]]
from evo0_eval.cli.main import main
main()
"""


@pytest.fixture
def big_protocol(tmp_path):
    """Enough trials that the first campaign cannot fit in the tables' empty root pages."""
    return write(tmp_path / "big.yaml", SMALL.replace("trials: 2", "trials: 40"))


@pytest.mark.slow
def test_full_disk_on_run_is_one_line_and_nothing_half_written(tmp_path, big_protocol):
    db = tmp_path / "t.db"
    open_store(str(db)).close()  # schema in place; the first campaign needs new pages
    r = subprocess.run(
        [
            sys.executable,
            "-c",
            FULL_DISK_CLI,
            "run",
            str(big_protocol),
            "--db",
            str(db),
            "--operator",
            "ann",
        ],
        input="\n",
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    assert_one_line(r, "the disk is full", "the last change was not saved")
    with sqlite3.connect(db) as conn:
        assert conn.execute("SELECT count(*) FROM campaigns").fetchone() == (0,)
    assert trial_count(db) == 0


def test_full_disk_in_a_session_rolls_back(tmp_path, big_protocol):
    store = open_store(str(tmp_path / "t.db"))
    store.engine.dispose()
    event.listen(
        store.engine,
        "connect",
        lambda dbapi_conn, _r: dbapi_conn.execute("PRAGMA max_page_count=1"),
    )
    with pytest.raises(UserError, match="t.db: the disk is full"):
        with store.session() as s:
            lifecycle.create_campaign(s, load_protocol(big_protocol))
    store.close()
    store = open_store(str(tmp_path / "t.db"))
    with store.session() as s:
        assert s.scalar(select(func.count()).select_from(m.Campaign)) == 0
        assert s.scalar(select(func.count()).select_from(m.Trial)) == 0
    store.close()


@pytest.mark.slow
def test_another_applications_sqlite_file_gets_no_tables(tmp_path, small_protocol):
    db = tmp_path / "shop.db"
    with sqlite3.connect(db) as conn:
        conn.execute("CREATE TABLE customers (id INTEGER PRIMARY KEY, name TEXT)")
        conn.execute("INSERT INTO customers VALUES (1, 'ann')")
    before = db.read_bytes()
    r = cli("run", str(small_protocol), "--db", str(db), "--operator", "ann", input="\n")
    assert_one_line(r, "not an evo0-eval database", "(customers)", "pass --db with a new file")
    for cmd in READERS:
        assert_one_line(cli(*cmd, "--db", str(db)), "not an evo0-eval database")
    with sqlite3.connect(db) as conn:
        names = [n for (n,) in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")]
    assert names == ["customers"] and db.read_bytes() == before


def test_db_failure_outside_a_session_is_one_line_too(tmp_path):
    """The CLI's last resort: an OperationalError that escaped every store boundary."""
    code = (
        "import sys; from evo0_eval.cli import main as cli_main\n"
        "def boom(): raise __import__('sqlalchemy').exc.OperationalError("
        "'INSERT INTO x', {}, Exception('database is locked'))\n"
        "cli_main.app = boom; cli_main.main()"
    )
    r = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=60,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    assert_one_line(r, "database: the database is busy")


def test_unexpected_errors_keep_their_traceback():
    """A bug (IntegrityError) is not dressed up as a user's mistake."""
    from sqlalchemy.exc import IntegrityError

    from evo0_eval.store.schema.db_errors import is_db_failure

    assert not is_db_failure(IntegrityError("INSERT", {}, Exception("UNIQUE constraint failed")))
    assert not is_db_failure(ValueError("x"))


def test_a_store_closes_its_connections_when_its_block_ends(tmp_path):
    """`with open_store(...)` (every CLI command) returns its pooled connections to no one:
    an engine left to the garbage collector closes them from `__del__` instead, with a
    ResourceWarning for psycopg's."""
    with open_store(str(tmp_path / "t.db")) as store:
        with store.session() as s:
            s.execute(select(func.count()).select_from(m.Campaign))
        assert store.engine.pool.checkedin() == 1  # the session's connection, pooled
    assert store.engine.pool.checkedin() == 0  # disposed: nothing left open
