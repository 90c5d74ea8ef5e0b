"""PostgreSQL-specific behaviour on a real server (tests/pg.py): migrations from an empty
database, concurrent first migrations, the half-migrated checks, another application's
database, a closed port, sequences after a bulk import, and one report, byte for byte equal
to SQLite's, for the same campaigns."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import pytest
from sqlalchemy import create_engine, func, select, text

from evo0_eval.errors import UserError
from evo0_eval.protocol import load_protocol
from evo0_eval.scoring import Outcome
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import (
    KNOWN_REVISIONS,
    SCHEMA_HEAD,
    alembic_config,
    current_revision,
    open_store,
)
from evo0_eval.store.writes import invalidation, lifecycle, outcome_versions
from tests.conftest import PROTOCOLS, REPO, cli
from tests.report.conftest import invoke, paper_outcome, record_all
from tests.store.test_db import READERS, assert_one_line
from tests.store.test_queries import _messy_outcome


@pytest.fixture
def empty_pg(pg_server) -> str:
    """A database with no tables at all (not a copy of the migrated template)."""
    return pg_server.fresh_url(migrated=False)


def _tables(url: str) -> set[str]:
    engine = create_engine(url)
    with engine.connect() as conn:
        names = set(
            conn.execute(
                text("SELECT tablename FROM pg_tables WHERE schemaname = 'public'")
            ).scalars()
        )
    engine.dispose()
    return names


def test_empty_database_migrates_to_head_with_every_foreign_key(empty_pg):
    store = open_store(empty_pg)
    assert current_revision(store.engine) == SCHEMA_HEAD
    with store.engine.connect() as conn:
        fks = set(
            conn.execute(text("SELECT conname FROM pg_constraint WHERE contype = 'f'")).scalars()
        )
    store.close()
    assert "fk_trial_outcome" in fks  # trials <-> outcomes: added after both tables exist


def test_reading_commands_do_not_create_tables(empty_pg):
    with pytest.raises(UserError, match="no evo0-eval database here"):
        open_store(empty_pg, create=False)
    assert _tables(empty_pg) == set()


@pytest.mark.slow
def test_simultaneous_first_opens_migrate_once(empty_pg):
    """pg_advisory_xact_lock serialises the first migrations, as BEGIN IMMEDIATE does on
    SQLite: without it two creators collide on `relation already exists`."""
    code = "import sys; from evo0_eval.store.schema.db import open_store; open_store(sys.argv[1]).close()"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code, empty_pg], env=env, stderr=subprocess.PIPE, text=True
        )
        for _ in range(4)
    ]
    errors = [p.communicate(timeout=120)[1] for p in procs]
    assert [p.returncode for p in procs] == [0] * 4, errors
    engine = create_engine(empty_pg)
    with engine.connect() as conn:
        assert conn.execute(text("SELECT version_num FROM alembic_version")).scalars().all() == [
            SCHEMA_HEAD
        ]
    engine.dispose()


def test_old_revision_is_migrated_with_its_data(empty_pg, small_protocol):
    from alembic import command

    engine = create_engine(empty_pg)
    with engine.begin() as conn:
        command.upgrade(alembic_config(conn), KNOWN_REVISIONS[0])
        conn.execute(
            text(
                "INSERT INTO campaigns (protocol_name, protocol_version, "
                "protocol_sha256, protocol_json, protocol_source, protocol_path, seed, "
                "app_version, backend, created_at) VALUES ('x', '1', 's', '{}', '', '',"
                " 1, '0', 'operator', now())"
            )
        )
    engine.dispose()
    store = open_store(empty_pg)
    assert current_revision(store.engine) == SCHEMA_HEAD
    with store.session() as s:
        assert s.scalar(select(func.count()).select_from(m.Campaign)) == 1
        camp = lifecycle.create_campaign(s, load_protocol(small_protocol))  # the sequence goes on
        assert camp.id == 2
    store.close()


def test_complete_revision_without_version_row_is_stamped(empty_pg):
    """The half-migrated checks compare table and index names, which PostgreSQL reports as
    SQLite does; such a database cannot arise here (DDL commits with its version row), but
    one restored without alembic_version is recognised all the same."""
    from alembic import command

    engine = create_engine(empty_pg)
    with engine.begin() as conn:
        command.upgrade(alembic_config(conn), KNOWN_REVISIONS[1])
        conn.execute(text("DROP TABLE alembic_version"))
    engine.dispose()
    store = open_store(empty_pg, create=False)
    assert current_revision(store.engine) == SCHEMA_HEAD
    store.close()


def test_another_applications_database_gets_no_tables(empty_pg):
    engine = create_engine(empty_pg)
    with engine.begin() as conn:
        conn.execute(text("CREATE TABLE customers (id integer primary key)"))
    engine.dispose()
    with pytest.raises(UserError, match="not an evo0-eval database.*customers"):
        open_store(empty_pg)
    assert _tables(empty_pg) == {"customers"}


@pytest.mark.slow
def test_closed_port_is_one_line_for_every_command(small_protocol):
    url = "postgresql+psycopg://ann:s3cret@127.0.0.1:1/evals"
    for cmd in (*READERS, ("run", str(small_protocol))):
        err = assert_one_line(
            cli(*cmd, "--db", url), "cannot reach the database server", "127.0.0.1", "port 1"
        )
        assert "s3cret" not in err


def test_over_long_protocol_text_is_one_line(pg_url, small_protocol, tmp_path):
    long = tmp_path / "long.yaml"
    long.write_text(small_protocol.read_text().replace("version: 1", "version: " + "v" * 80))
    err = assert_one_line(
        cli("run", str(long), "--db", pg_url, input="quit\n"),
        "longer than its database column",
        "character varying(64)",
    )
    assert "INSERT" not in err


@pytest.mark.slow
def test_env_variable_names_the_server(pg_url, small_protocol):
    r = cli("run", str(small_protocol), input="", env={"EVO0_EVAL_DB": pg_url})
    assert "Traceback" not in r.stderr, r.stderr
    r = cli("campaigns", env={"EVO0_EVAL_DB": pg_url})
    assert r.returncode == 0 and "small" in r.stdout, r.stdout + r.stderr


def test_ordinary_writes_after_a_bulk_import(pg_url, tmp_path):
    """Imported rows carry explicit ids; the sequences must be moved past them, or the next
    invalidation's replacement trial collides with an imported id."""
    sqlite_db = str(tmp_path / "src.db")
    record_all(sqlite_db, PROTOCOLS / "realworld.yaml", paper_outcome)
    out = tmp_path / "trials.csv"
    assert invoke("export", "--db", sqlite_db, "--out", str(out)).returncode == 0
    res = invoke(
        "import", str(out), "--protocol", str(PROTOCOLS / "realworld.yaml"), "--db", pg_url
    )
    assert res.returncode == 0, res.stdout + res.stderr
    store = open_store(pg_url)
    with store.session() as s:
        trial = s.scalars(select(m.Trial).where(m.Trial.status == m.DONE)).first()
        repl = invalidation.invalidate(s, trial, "camera unplugged", "ann")
        assert repl.id == s.scalar(select(func.max(m.Trial.id)))
        outcome_versions.record_outcome(s, repl, Outcome(success=True), "ann")
    store.close()


def _without_times(value):
    """The report minus what differs between two recordings of the same campaigns: clock
    times and the database's own location."""
    if isinstance(value, dict):
        return {
            k: _without_times(v)
            for k, v in value.items()
            if not (k.endswith("_at") or k in ("generated", "database", "db"))
        }
    if isinstance(value, list):
        return [_without_times(v) for v in value]
    if isinstance(value, str):  # a clock time inside a sentence (a deviation's "unblinded at")
        return re.sub(r"\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d(\.\d+)?", "<time>", value)
    return value


def _report(db: str) -> dict:
    res = invoke("report", "--db", db, "--format", "json", "--out", "-")
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout)


def _record_both(db: str) -> None:
    record_all(db, PROTOCOLS / "realworld.yaml", paper_outcome)
    record_all(
        db,
        PROTOCOLS / "robustness.yaml",
        _messy_outcome,
        operator="bob",
        binding=lambda t: "scripted:noisy?depth_mm=20" if t.policy == "pi0" else None,
    )


@pytest.mark.slow
def test_report_json_is_the_same_on_sqlite_and_postgresql(pg_url, tmp_path, monkeypatch):
    # One campaign secret for both recordings: a blinded campaign's arm order is drawn from
    # it, so the same secret gives the same trials on both backends (the point of the test).
    monkeypatch.setattr("evo0_eval.schedule.planner.new_secret", lambda: "5e" * 16)
    sqlite_db = str(tmp_path / "same.db")
    _record_both(sqlite_db)
    _record_both(pg_url)
    on_sqlite, on_pg = _report(sqlite_db), _report(pg_url)
    assert json.dumps(_without_times(on_pg), sort_keys=False) == json.dumps(
        _without_times(on_sqlite), sort_keys=False
    )
