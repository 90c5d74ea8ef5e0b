"""What a database file holds, compared with what each migration creates.

Before migrations ran in a transaction, a kill could leave tables without their Alembic
version row ("half-migrated"): every later run then failed with `table campaigns already
exists`. This module tells such a file apart from a fresh one, from an evo0-eval database at
some revision, and from another application's database, so db.py can stamp the revision whose
schema the file matches exactly, or refuse with one line saying what to do.

The fingerprints are table, column and index names, which PostgreSQL's inspector reports as
SQLite's does, so the same checks serve both. On PostgreSQL a half-migrated database cannot
arise from a kill (its DDL is transactional), but one restored without its version row is
recognised and stamped all the same (tests/store/test_postgres.py)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

from sqlalchemy import inspect, text
from sqlalchemy.engine import Connection

# The migration chain, oldest first (tests/store/test_migrations.py checks it against the
# scripts): db.py steps through it one revision per transaction.
SCHEMA_HEAD = "0010"
KNOWN_REVISIONS = (
    "0001",
    "0002",
    "0003",
    "0004",
    "0005",
    "0006",
    "0007",
    "0008",
    "0009",
    "0010",
)
MIGRATIONS_DIR = Path(__file__).with_name("migrations")
VERSION_TABLE = "alembic_version"

# table -> (column names, index names): enough to recognise a revision, ignores types.
Fingerprint = dict[str, tuple[frozenset[str], frozenset[str]]]


@dataclass(frozen=True)
class DbState:
    revision: str | None  # the version row, None when the table or the row is missing
    tables: frozenset[str]  # user tables, without alembic_version and sqlite_*
    fingerprint: Fingerprint


def read_revision(conn: Connection) -> str | None:
    if not inspect(conn).has_table(VERSION_TABLE):
        return None
    return conn.execute(text(f"SELECT version_num FROM {VERSION_TABLE}")).scalar()


def fingerprint(conn: Connection) -> Fingerprint:
    insp = inspect(conn)
    out: Fingerprint = {}
    for table in insp.get_table_names():
        if table == VERSION_TABLE or table.startswith("sqlite_"):
            continue
        cols = frozenset(c["name"] for c in insp.get_columns(table))
        idx = frozenset(name for i in insp.get_indexes(table) if (name := i.get("name")))
        out[table] = (cols, idx)
    return out


def read_state(conn: Connection) -> DbState:
    fp = fingerprint(conn)
    return DbState(read_revision(conn), frozenset(fp), fp)


@lru_cache(maxsize=1)
def revision_fingerprints() -> tuple[tuple[str, Fingerprint], ...]:
    """The schema right after each revision, built by running the real migrations on an
    in-memory database, so a new migration is covered without a hand-kept list."""
    from alembic import command
    from sqlalchemy import create_engine

    engine = create_engine("sqlite://")
    out = []
    try:
        with engine.connect() as conn:
            for rev in KNOWN_REVISIONS:
                with conn.begin():
                    command.upgrade(alembic_config(conn), rev)
                    out.append((rev, fingerprint(conn)))
    finally:
        engine.dispose()
    return tuple(out)


def alembic_config(conn: Connection):
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS_DIR))
    cfg.attributes["connection"] = conn
    return cfg


def our_tables() -> frozenset[str]:
    return frozenset().union(*(fp.keys() for _, fp in revision_fingerprints()))


def matching_revision(state: DbState) -> str | None:
    """The newest revision whose schema equals the file's exactly, or None."""
    for rev, fp in reversed(revision_fingerprints()):
        if fp == state.fingerprint:
            return rev
    return None


def foreign_tables(state: DbState) -> list[str]:
    return sorted(state.tables - our_tables())


def has_rows(conn: Connection, tables: frozenset[str]) -> bool:
    for table in sorted(tables & our_tables()):  # names from our own migrations: safe to quote
        if conn.execute(text(f'SELECT 1 FROM "{table}" LIMIT 1')).first() is not None:
            return True
    return False


def short_list(names: list[str], limit: int = 4) -> str:
    shown = ", ".join(names[:limit])
    return shown + (f" and {len(names) - limit} more" if len(names) > limit else "")
