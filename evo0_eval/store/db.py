"""Engine set-up: durable SQLite defaults, migrations to head, and a clear error for a DB
written by a newer evo0-eval."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from sqlalchemy import create_engine, event, inspect, text
from sqlalchemy.engine import Engine
from sqlalchemy.orm import Session, sessionmaker

from evo0_eval.errors import UserError

DEFAULT_DB = "trials.db"
ENV_DB = "EVO0_EVAL_DB"
SCHEMA_HEAD = "0003"
KNOWN_REVISIONS = ("0001", "0002", "0003")
MIGRATIONS_DIR = Path(__file__).with_name("migrations")


class Store:
    def __init__(self, engine: Engine, label: str):
        self.engine = engine
        self.label = label
        self._sessions = sessionmaker(engine, expire_on_commit=False)

    @contextmanager
    def session(self) -> Iterator[Session]:
        with self._sessions() as s:
            yield s

    def close(self) -> None:
        self.engine.dispose()


def resolve_url(db: str | None) -> tuple[str, str]:
    """(SQLAlchemy URL, label shown to users) from --db, $EVO0_EVAL_DB or the default."""
    raw = db or os.environ.get(ENV_DB) or DEFAULT_DB
    if "://" in raw:
        return raw, raw
    path = Path(raw).expanduser()
    if not path.parent.exists():
        raise UserError(f"folder {str(path.parent)!r} does not exist", location=f"--db {raw}")
    if path.is_dir():
        raise UserError("is a folder, not a database file", location=f"--db {raw}")
    return f"sqlite:///{path}", str(path)


def open_store(db: str | None = None, *, create: bool = True) -> Store:
    url, label = resolve_url(db)
    if not create and url.startswith("sqlite:///") and not Path(url[len("sqlite:///"):]).exists():
        raise UserError("no evo0-eval database here (run `evo0-eval run` first, or pass --db)",
                        location=label)
    engine = create_engine(url)
    if engine.dialect.name == "sqlite":
        event.listen(engine, "connect", _sqlite_pragmas)
    try:
        _ensure_schema(engine, label, create)
    except UserError:
        engine.dispose()
        raise
    except Exception as exc:  # e.g. not a database, permission denied
        engine.dispose()
        raise UserError(f"cannot open database: {str(exc).splitlines()[0]}", location=label) from None
    return Store(engine, label)


def _sqlite_pragmas(dbapi_conn, _record) -> None:
    cur = dbapi_conn.cursor()
    cur.execute("PRAGMA busy_timeout=10000")
    cur.execute("PRAGMA journal_mode=WAL")
    cur.execute("PRAGMA synchronous=FULL")
    cur.execute("PRAGMA foreign_keys=ON")
    cur.close()


def current_revision(engine: Engine) -> str | None:
    with engine.connect() as conn:
        if not inspect(conn).has_table("alembic_version"):
            return None
        return conn.execute(text("SELECT version_num FROM alembic_version")).scalar()


def _ensure_schema(engine: Engine, label: str, create: bool) -> None:
    rev = current_revision(engine)
    if rev == SCHEMA_HEAD:
        return
    if rev is not None and rev not in KNOWN_REVISIONS:
        raise UserError(
            f"database schema revision {rev} is newer than this evo0-eval knows "
            f"(up to {SCHEMA_HEAD}); upgrade evo0-eval", location=label)
    if rev is None and not create:
        raise UserError("no evo0-eval database here", location=label)
    upgrade(engine)


def upgrade(engine: Engine) -> None:
    """Run Alembic migrations to head inside one connection (each revision transactional)."""
    from alembic import command
    from alembic.config import Config

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS_DIR))
    with engine.begin() as conn:
        cfg.attributes["connection"] = conn
        command.upgrade(cfg, "head")
