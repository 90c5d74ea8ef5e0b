"""A killed import leaves its private `.NAME.PID.new` file (issue 26, item 10); a later import,
or any open of the store, removes it, and only it: never a live import's file, never another
name.

The killed import is real: a child process writes into `store_kept_on_success` and SIGKILLs
itself inside the block, so the file is what a `kill -9` leaves, journal and all.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path

from evo0_eval.store.schema.db import open_store
from tests.conftest import PROTOCOLS
from tests.report.conftest import invoke

PROTOCOL = str(PROTOCOLS / "realworld.yaml")
CSV = "task,policy,initial,success\n" + "".join(
    f"peg_in_hole,{p},{i},y\n" for i in range(1, 11) for p in ("pi0", "evo0")
)

KILLED_IMPORT = textwrap.dedent("""
    import os, signal, sys
    from sqlalchemy import text
    from evo0_eval.store.schema.db import store_kept_on_success
    with store_kept_on_success(sys.argv[1]) as store, store.session() as s:
        s.execute(text("CREATE TABLE filler (x)"))
        s.execute(text("INSERT INTO filler SELECT zeroblob(4096) FROM "
                       "(WITH RECURSIVE n(i) AS (SELECT 1 UNION ALL SELECT i + 1 FROM n "
                       "WHERE i < 500) SELECT i FROM n)"))
        s.flush()
        print(os.getpid(), flush=True)
        os.kill(os.getpid(), signal.SIGKILL)
""")

# A SQLite write transaction held open on a file, as a live import's is (by a process whose
# PID may mean nothing here: another host, another PID namespace).
HOLDER = textwrap.dedent("""
    import sqlite3, sys
    conn = sqlite3.connect(sys.argv[1], isolation_level=None)
    conn.execute("BEGIN IMMEDIATE")
    conn.execute("CREATE TABLE t (x)")
    print("ready", flush=True)
    sys.stdin.read()
    conn.rollback()
""")


def _killed_import(db: Path) -> int:
    r = subprocess.run(
        [sys.executable, "-c", KILLED_IMPORT, str(db)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert r.returncode == -9, r.stderr[-2000:]
    return int(r.stdout.split()[0])


def _hidden(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith("."))


def _dead_pid() -> int:
    child = subprocess.Popen([sys.executable, "-c", "pass"])
    child.wait()
    return child.pid


def test_a_later_import_removes_what_a_killed_import_left(tmp_path):
    db = tmp_path / "new.db"
    pid = _killed_import(db)
    left = _hidden(tmp_path)
    assert f".new.db.{pid}.new" in left and not db.exists(), left
    assert (tmp_path / f".new.db.{pid}.new").stat().st_size > 0
    data = tmp_path / "ok.csv"
    data.write_text(CSV)
    res = invoke("import", str(data), "--protocol", PROTOCOL, "--db", str(db))
    assert res.returncode == 0, res.stderr
    assert _hidden(tmp_path) == [] and db.exists()


def test_opening_an_existing_store_removes_them_too(tmp_path):
    db = tmp_path / "t.db"
    open_store(str(db)).close()
    pid = _killed_import(tmp_path / "t.db.other")  # a new file beside, then killed
    assert _hidden(tmp_path) == [f".t.db.other.{pid}.new"]
    dead = _dead_pid()
    for suffix in ("", "-journal", "-wal", "-shm"):
        (tmp_path / f".t.db.{dead}.new{suffix}").write_bytes(b"x" * 10)
    (tmp_path / f".t.db.{_dead_pid()}.new-wal").write_bytes(b"x")  # a companion alone
    open_store(str(db), create=False).close()
    assert _hidden(tmp_path) == [f".t.db.other.{pid}.new"]  # another database's: kept
    open_store(str(tmp_path / "t.db.other")).close()
    assert _hidden(tmp_path) == []


def test_only_dead_imports_files_of_the_exact_name_are_removed(tmp_path):
    db = tmp_path / "t.db"
    dead = _dead_pid()
    kept = [
        f".t.db.{os.getpid()}.new",  # this process's own, being built
        f".t.db.{os.getppid()}.new",  # a live process's
        f".t.db.{dead}.new.bak",
        f".t.db.{dead}.newer",
        f"t.db.{dead}.new",
        f".t.db.x{dead}.new",
        ".t.db.0.new",
        f"..t.db.{dead}.new",
        f".T.db.{dead}.new",
        f".t.db.{dead}.new-wal2",
        f".t.db.{dead}.{dead}.new",
    ]
    for name in kept:
        (tmp_path / name).write_bytes(b"keep")
    (tmp_path / f".t.db.{dead}.new").mkdir(parents=True)  # not a file: left alone
    open_store(str(db)).close()
    left = sorted(
        p.name for p in tmp_path.iterdir() if not p.name.startswith("t.db") or p.name in kept
    )
    assert left == sorted([*kept, f".t.db.{dead}.new"])
    assert all((tmp_path / n).read_bytes() == b"keep" for n in kept)


def test_a_file_another_process_is_writing_is_kept_whatever_its_pid(tmp_path):
    """The PID in the name is dead here, but a live SQLite transaction holds the file (an
    import from another PID namespace or host): it is not removed until that ends."""
    db = tmp_path / "t.db"
    busy = tmp_path / f".t.db.{_dead_pid()}.new"
    holder = subprocess.Popen(
        [sys.executable, "-c", HOLDER, str(busy)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        assert holder.stdout.readline().strip() == "ready"
        open_store(str(db)).close()
        assert busy.exists()
    finally:
        holder.communicate("", timeout=60)
    open_store(str(db)).close()
    assert not busy.exists()
