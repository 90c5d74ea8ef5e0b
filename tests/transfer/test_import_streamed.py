"""A streamed import (transfer/loading.py): pieces stored while the next is checked, yet
all or nothing, and a new database file appears only when the import succeeded."""

from __future__ import annotations

import sqlite3
import threading
import time

import pytest
from sqlalchemy import func, select

from evo0_eval.errors import UserError
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store, store_kept_on_success
from evo0_eval.store.writes import bulk_pieces
from evo0_eval.transfer import columns
from evo0_eval.transfer.loading import Prefetched
from tests.conftest import PROTOCOLS
from tests.report.conftest import invoke

PROTOCOL = str(PROTOCOLS / "realworld.yaml")
GOOD = "".join(f"peg_in_hole,{p},{i},y\n" for i in range(1, 11) for p in ("pi0", "evo0"))


@pytest.fixture
def small_pieces(monkeypatch):
    """Pieces of 4 rows, and files past 5 rows count as big: streamed, codes not drawn."""
    monkeypatch.setattr(columns, "CHUNK", 4)
    monkeypatch.setattr(bulk_pieces, "DRAWN_CODES_MAX", 5)


def _campaigns(db: str) -> int:
    store = open_store(db, create=False)
    try:
        with store.session() as s:
            return s.scalar(select(func.count()).select_from(m.Campaign))
    finally:
        store.close()


def test_a_bad_row_after_stored_pieces_rolls_them_back(tmp_path, db_url, small_pieces):
    """The column path has stored pieces when it meets the bad row: the transaction rolls
    back, and the row path names the line."""
    ok = tmp_path / "ok.csv"
    ok.write_text("task,policy,initial,success\n" + GOOD)
    assert invoke("import", str(ok), "--protocol", PROTOCOL, "--db", db_url).returncode == 0
    bad = tmp_path / "bad.csv"
    bad.write_text("task,policy,initial,success\n" + GOOD.replace("evo0,10,y", "evo0,10,maybe"))
    res = invoke("import", str(bad), "--protocol", PROTOCOL, "--db", db_url)
    assert res.returncode == 1 and f"{bad}:21: " in res.stderr, res.stderr
    assert _campaigns(db_url) == 1


def test_a_failed_streamed_import_creates_no_database(tmp_path, small_pieces):
    bad = tmp_path / "bad.csv"
    bad.write_text("task,policy,initial,success\n" + GOOD + "peg_in_hole,pi0,1,n\n")
    db = tmp_path / "new.db"
    res = invoke("import", str(bad), "--protocol", PROTOCOL, "--db", str(db))
    assert res.returncode == 1 and f"{bad}:22: " in res.stderr, res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.csv"]


def test_a_streamed_import_into_a_new_file(tmp_path, small_pieces):
    ok = tmp_path / "ok.csv"
    ok.write_text("task,policy,initial,success\n" + GOOD)
    db = tmp_path / "new.db"
    res = invoke("import", str(ok), "--protocol", PROTOCOL, "--db", str(db))
    assert res.returncode == 0 and "imported 20 trials into campaign 1" in res.stdout
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new.db", "ok.csv"]
    assert _campaigns(str(db)) == 1
    with sqlite3.connect(db) as conn:  # built without WAL, handed over with it, whole
        assert conn.execute("PRAGMA journal_mode").fetchone() == ("wal",)
        assert conn.execute("PRAGMA integrity_check").fetchone() == ("ok",)


def test_a_database_created_meanwhile_is_kept(tmp_path):
    db = tmp_path / "new.db"
    with pytest.raises(UserError, match="created here while the import ran"):
        with store_kept_on_success(str(db)):
            db.write_bytes(b"someone else's")
    assert db.read_bytes() == b"someone else's"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["new.db"]


def test_prefetched_keeps_order_and_raises_where_the_source_did():
    def items():
        yield from range(5)
        raise ValueError("row 6")

    got = []
    with pytest.raises(ValueError, match="row 6"):
        with Prefetched(items()) as it:
            for x in it:
                got.append(x)
    assert got == [0, 1, 2, 3, 4]


def test_prefetched_stops_its_thread_when_the_consumer_leaves():
    produced = []

    def endless():
        n = 0
        while True:
            produced.append(n)
            yield n
            n += 1

    with pytest.raises(RuntimeError):
        with Prefetched(endless()) as it:
            next(it)
            raise RuntimeError("the database failed")
    time.sleep(0.1)
    assert not any(t.name == "import-check" for t in threading.enumerate())
    assert len(produced) <= 5  # a few ahead, not the whole source
