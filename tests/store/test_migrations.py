"""SQLite-only where a test builds or kills a SQLite file: PostgreSQL's migrations are one
transaction per revision on the server, covered by tests/store/test_postgres.py.

Migrations are atomic: kill -9 at any statement of a migration leaves a usable DB; a file
half-migrated by an older build is stamped when it matches a revision, refused otherwise."""

from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys

import pytest
from sqlalchemy import create_engine, inspect, text

from evo0_eval.errors import UserError
from evo0_eval.protocol import load_protocol
from evo0_eval.store.schema.db import (
    KNOWN_REVISIONS,
    SCHEMA_HEAD,
    alembic_config,
    current_revision,
    open_store,
)
from evo0_eval.store.schema.state import matching_revision, read_state
from evo0_eval.store.writes import lifecycle, lookups
from tests.conftest import REPO

# The child opens the DB and stops after every statement run on that file, until the parent
# answers a line: the parent kills it with SIGKILL at an exact statement, no timing involved.
CHILD = """
import sys
from sqlalchemy import event
from sqlalchemy.engine import Engine
target = sys.argv[1]
def pause(conn, cursor, statement, params, context, executemany):
    if (conn.engine.url.database or "").endswith(target):
        sys.stdout.write(" ".join(statement.split()[:2]) + "\\n")
        sys.stdout.flush()
        sys.stdin.readline()
event.listen(Engine, "after_cursor_execute", pause)
from evo0_eval.store.schema.db import open_store
open_store(target).close()
print("done", flush=True)
"""


def migrate_in_child(db, kill_at: int | None = None) -> tuple[list[str], int]:
    """Open `db` in a child process; SIGKILL it right after statement number `kill_at`."""
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        [sys.executable, "-c", CHILD, str(db)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        text=True,
        env=env,
    )
    seen: list[str] = []
    with proc:
        for line in proc.stdout:
            if line.startswith("done"):
                break
            seen.append(line.strip())
            if kill_at is not None and len(seen) - 1 == kill_at:
                proc.send_signal(signal.SIGKILL)
                break
            proc.stdin.write("\n")
            proc.stdin.flush()
        proc.wait(timeout=120)
    return seen, proc.returncode


def kill_points(statements: list[str], extra: int = 5) -> list[int]:
    """Every write (DDL, BEGIN, version row) plus a few reads chosen at random."""
    writes = [i for i, s in enumerate(statements) if not s.startswith(("PRAGMA", "SELECT"))]
    reads = sorted(set(range(len(statements))) - set(writes))
    return sorted(writes + random.Random(14).sample(reads, min(extra, len(reads))))


SAMPLE = 4  # kill points in the fast lane; the rest run under the `slow` marker


def share(statements: list[str], points: list[int], part: str) -> list[int]:
    """The fast lane's sample of `points` (each version-row write, where a revision becomes
    recorded, plus a few spread evenly) or, for part "rest", every other point: the two parts
    together are the full set, and each point is killed once per run of the whole suite."""
    version = {
        k for k in points if statements[k].startswith(("UPDATE alembic_version", "INSERT INTO"))
    }
    step = max(1, len(points) // SAMPLE)
    sampled = version | set(points[::step]) | {points[-1]}
    chosen = sampled if part == "sample" else set(points) - sampled
    return sorted(chosen)


PARTS = [
    pytest.param("sample", id="sampled"),
    pytest.param("rest", id="every-other-point", marks=pytest.mark.slow),
]


def assert_consistent(db) -> None:
    """The recorded revision's schema is exactly what the file holds (or it is empty)."""
    engine = create_engine(f"sqlite:///{db}")
    try:
        with engine.connect() as conn:
            state = read_state(conn)
    finally:
        engine.dispose()
    if state.revision is None:
        assert not state.tables, f"tables without a version row: {sorted(state.tables)}"
    else:
        assert matching_revision(state) == state.revision


@pytest.mark.parametrize("part", PARTS)
def test_kill_during_first_migration_never_bricks(tmp_path, small_protocol, part):
    statements, rc = migrate_in_child(tmp_path / "probe.db")
    assert rc == 0 and any(s.startswith("CREATE TABLE") for s in statements)
    points = kill_points(statements)
    assert len(points) >= 15
    for k in share(statements, points, part):
        db = tmp_path / f"kill{k}.db"
        _, rc = migrate_in_child(db, kill_at=k)
        assert rc == -signal.SIGKILL, f"child finished before statement {k}"
        assert_consistent(db)
        store = open_store(str(db))  # every later command works
        assert current_revision(store.engine) == SCHEMA_HEAD
        with store.session() as s:
            lifecycle.create_campaign(s, load_protocol(small_protocol))
        store.close()


CAMPAIGN_ROW = (
    "INSERT INTO campaigns (id, protocol_name, protocol_version, protocol_sha256, "
    "protocol_json, protocol_source, protocol_path, seed, app_version, backend, "
    "created_at) VALUES (1, 'p', '1', 'x', '{}', '', '', 1, '0', 'operator', "
    "'2024-01-01')"
)
TRIAL_ROW = (
    "INSERT INTO trials (campaign_id, seq, task, initial, initial_index, policy, code, "
    "pair, status) VALUES (1, :seq, 'ring', 'a', 0, 'pi0', :code, 0, 'pending')"
)


def _db_at_first_revision_with_a_campaign(path, trials: int = 5) -> int:
    """Rows written in SQL at revision 0001, so later model changes do not break the seed."""
    from alembic import command

    engine = create_engine(f"sqlite:///{path}")
    with engine.begin() as conn:
        command.upgrade(alembic_config(conn), KNOWN_REVISIONS[0])
    with engine.begin() as conn:
        conn.execute(text(CAMPAIGN_ROW))
        for seq in range(trials):
            conn.execute(text(TRIAL_ROW), {"seq": seq, "code": f"C{seq}"})
    engine.dispose()
    return trials


@pytest.mark.parametrize("part", PARTS)
def test_kill_during_a_later_migration_keeps_the_data(tmp_path, part):
    seed_db = tmp_path / "seed.db"
    trials = _db_at_first_revision_with_a_campaign(seed_db)
    probe = tmp_path / "probe.db"
    shutil.copy(seed_db, probe)
    statements, rc = migrate_in_child(probe)
    assert rc == 0 and any(s.startswith("CREATE INDEX") for s in statements)
    for k in share(statements, kill_points(statements, extra=3), part):
        db = tmp_path / f"kill{k}.db"
        shutil.copy(seed_db, db)
        _, rc = migrate_in_child(db, kill_at=k)
        assert rc == -signal.SIGKILL
        assert_consistent(db)
        assert current_revision(create_engine(f"sqlite:///{db}")) in KNOWN_REVISIONS
        store = open_store(str(db), create=False)
        assert current_revision(store.engine) == SCHEMA_HEAD
        with store.session() as s:
            assert lookups.count_status(s, 1, "pending") == trials
        store.close()


def test_simultaneous_first_opens_migrate_once(tmp_path):
    db = tmp_path / "race.db"
    code = "import sys; from evo0_eval.store.schema.db import open_store; open_store(sys.argv[1]).close()"
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code, str(db)], env=env, stderr=subprocess.PIPE, text=True
        )
        for _ in range(4)
    ]
    errors = [p.communicate(timeout=120)[1] for p in procs]
    assert [p.returncode for p in procs] == [0] * 4, errors
    assert_consistent(db)


# --- files left by a build whose migrations ran in autocommit --------------------------------


def _prefix_build(path, *, revision: str, keep_row: str | None, drop: tuple[str, ...] = ()):
    """Apply `revision` the old way, then lose its version row (or keep an older one)."""
    from alembic import command

    engine = create_engine(f"sqlite:///{path}")
    with engine.begin() as conn:
        command.upgrade(alembic_config(conn), revision)
        for table in drop:
            conn.execute(text(f"DROP TABLE {table}"))
        if keep_row is None:
            conn.execute(text("DELETE FROM alembic_version"))
        else:
            conn.execute(text("UPDATE alembic_version SET version_num = :r"), {"r": keep_row})
    engine.dispose()


@pytest.mark.parametrize("empty_version_table", [True, False])
def test_complete_first_revision_without_version_row_is_stamped(tmp_path, empty_version_table):
    db = tmp_path / "half.db"
    _prefix_build(db, revision=KNOWN_REVISIONS[0], keep_row=None)
    if not empty_version_table:
        with create_engine(f"sqlite:///{db}").begin() as conn:
            conn.execute(text("DROP TABLE alembic_version"))
    store = open_store(str(db))
    assert current_revision(store.engine) == SCHEMA_HEAD
    store.close()
    assert_consistent(db)


def test_later_revision_applied_but_row_left_behind_is_stamped(tmp_path):
    db = tmp_path / "half.db"
    _prefix_build(db, revision=KNOWN_REVISIONS[1], keep_row=KNOWN_REVISIONS[0])
    store = open_store(str(db), create=False)  # would fail with "index ... already exists"
    assert current_revision(store.engine) == SCHEMA_HEAD
    store.close()


def test_partial_first_revision_is_refused_with_the_fix(tmp_path):
    db = tmp_path / "half.db"
    _prefix_build(
        db,
        revision=KNOWN_REVISIONS[0],
        keep_row=None,
        drop=("outcome_stages", "outcomes", "events"),
    )
    with pytest.raises(UserError, match=r"half-migrated .*holds no trials: delete .*half\.db"):
        open_store(str(db))
    with create_engine(f"sqlite:///{db}").begin() as conn:
        conn.execute(text(CAMPAIGN_ROW))
    with pytest.raises(UserError, match="holds data: restore it from a backup"):
        open_store(str(db))
    with create_engine(f"sqlite:///{db}").connect() as conn:
        assert "outcomes" not in inspect(conn).get_table_names()  # nothing added to it


def test_another_applications_alembic_db_is_not_ours(tmp_path):
    db = tmp_path / "other.db"
    with create_engine(f"sqlite:///{db}").begin() as conn:
        conn.execute(text("CREATE TABLE users (id INTEGER PRIMARY KEY)"))
        conn.execute(text("CREATE TABLE alembic_version (version_num VARCHAR(32))"))
        conn.execute(text("INSERT INTO alembic_version VALUES ('ae1027a6acf')"))
    with pytest.raises(UserError, match=r"not an evo0-eval database.*\(users\)"):
        open_store(str(db))


def test_known_revisions_are_alembics_chain_in_order():
    """db.py steps through KNOWN_REVISIONS one by one: it must be the scripts' chain, oldest
    first, ending at SCHEMA_HEAD."""
    from alembic.config import Config
    from alembic.script import ScriptDirectory

    from evo0_eval.store.schema.state import MIGRATIONS_DIR

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS_DIR))
    chain = [s.revision for s in ScriptDirectory.from_config(cfg).walk_revisions()][::-1]
    assert tuple(chain) == KNOWN_REVISIONS and chain[-1] == SCHEMA_HEAD
