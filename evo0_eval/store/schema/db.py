"""Engine set-up: durable SQLite defaults, migrations to head (each revision atomic), a clear
error for a DB written by a newer evo0-eval, and one-line errors for every DB failure.

Two dialects are supported and tested: SQLite (a file) and PostgreSQL (a
`postgresql+psycopg://` URL). SQLite gets its pragmas, WAL and `BEGIN IMMEDIATE`; PostgreSQL
has transactional DDL of its own and serialises first migrations with an advisory lock."""

from __future__ import annotations

import errno
import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from sqlalchemy import create_engine, event, text
from sqlalchemy.engine import Connection, Engine
from sqlalchemy.orm import Session, sessionmaker

from evo0_eval.errors import UserError
from evo0_eval.store.schema import state as st
from evo0_eval.store.schema.db_errors import db_failure, engine_failure, is_db_failure
from evo0_eval.store.schema.staging import remove_stale, staging_path
from evo0_eval.store.schema.state import KNOWN_REVISIONS, SCHEMA_HEAD, alembic_config
from evo0_eval.store.schema.tampered import changed_outside

DEFAULT_DB = "trials.db"
ENV_DB = "EVO0_EVAL_DB"
PG_CONNECT_TIMEOUT_S = 10  # an unreachable server is one line after this, not a long hang
MIGRATION_LOCK = "evo0-eval:migrations"


class Store:
    def __init__(self, engine: Engine, label: str):
        self.engine = engine
        self.label = label
        self._sessions = sessionmaker(engine, expire_on_commit=False)

    @contextmanager
    def session(self) -> Iterator[Session]:
        """A session whose DB failures (read-only file, full disk, busy past the timeout) leave
        the block as one-line UserErrors; the session's own rollback has already run, so
        nothing half-written stays."""
        try:
            with self._sessions() as s:
                yield s
            return
        except Exception as exc:
            if is_db_failure(exc):
                raise db_failure(exc, self.label) from None
            tampered = changed_outside(exc, self.engine, self.label)  # store/schema/tampered.py
            if tampered is None:
                raise
        raise tampered  # outside the handler: the reader's traceback is not kept with it

    def close(self) -> None:
        self.engine.dispose()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *_exc: object) -> None:
        """A command's store is closed as it ends: an engine left to the garbage collector
        closes its pooled connections from `__del__` (a ResourceWarning for psycopg's)."""
        self.close()


def resolve_url(db: str | None) -> tuple[str, str]:
    """(SQLAlchemy URL, label shown to users) from --db, $EVO0_EVAL_DB or the default."""
    raw = db or os.environ.get(ENV_DB) or DEFAULT_DB
    if "://" in raw:
        return raw, _url_label(raw)
    path = Path(raw).expanduser()
    if not path.parent.exists():
        raise UserError(f"folder {str(path.parent)!r} does not exist", location=f"--db {raw}")
    if path.is_dir():
        raise UserError("is a folder, not a database file", location=f"--db {raw}")
    return f"sqlite:///{path}", str(path)


def _url_label(raw: str) -> str:
    """The URL as shown in messages: a password in it is masked."""
    from sqlalchemy.engine import make_url

    try:
        url = make_url(raw)
    except Exception:  # noqa: BLE001 - unparsable: open_store reports it
        return raw
    return url.render_as_string(hide_password=True) if url.password else raw


def _sqlite_file(url: str) -> Path | None:
    """The file a sqlite URL names (also `sqlite:///file:PATH?mode=ro&uri=true`), else None."""
    if not url.startswith("sqlite:///"):
        return None
    from sqlalchemy.engine import make_url

    database = make_url(url).database or ""
    if make_url(url).query.get("uri") == "true" and database.startswith("file:"):
        database = database[len("file:") :]
    return Path(database) if database and database != ":memory:" else None


def open_store(db: str | None = None, *, create: bool = True) -> Store:
    url, label = resolve_url(db)
    path = _sqlite_file(url)
    if path is not None:
        remove_stale(path)  # what a killed import left beside it
    if not create and path is not None and not path.exists():
        raise UserError(
            "no evo0-eval database here (run `evo0-eval run` first, or pass --db)", location=label
        )
    return _open(url, label, create)


@contextmanager
def store_kept_on_success(db: str | None = None) -> Iterator[Store]:
    """A store for one all-or-nothing write that may begin before its input is all checked
    (a streamed import). An existing database is used as is: the write's transaction rolls
    back on failure. A new SQLite file is built under a temporary name beside it and linked
    into place only if the block succeeds, so a failed write leaves no file behind and a
    reader never sees a half-made one; a killed one leaves it, and the next open of the
    store removes it (store/schema/staging.py)."""
    url, label = resolve_url(db)
    path = _sqlite_file(url)
    if path is None or path.exists():
        store = open_store(db)
        try:
            yield store
        finally:
            store.close()
        return
    remove_stale(path)
    staging = staging_path(path)
    try:
        store = _open(f"sqlite:///{staging}", label, True)
        _unshared(store.engine)
        try:
            yield store
        finally:
            store.close()
        _made_durable(staging)
        _link_into_place(staging, path, label)
    finally:
        for leftover in (staging, Path(f"{staging}-wal"), Path(f"{staging}-shm")):
            leftover.unlink(missing_ok=True)


def _unshared(engine: Engine) -> None:
    """A file nobody else can see yet needs neither WAL nor a sync per commit: its pages go
    straight into the file, once, instead of into the WAL and then again at the checkpoint
    (a crash leaves only the temporary name behind). `_made_durable` syncs it before it
    gets its real name."""
    engine.dispose()  # connections made from here on get the pragmas
    event.listen(engine, "connect", _unshared_pragmas)


def _unshared_pragmas(dbapi_conn, _record) -> None:
    cur = dbapi_conn.cursor()
    cur.execute("PRAGMA journal_mode=MEMORY")
    cur.execute("PRAGMA synchronous=OFF")
    cur.close()


def _made_durable(staging: Path) -> None:
    """WAL back on (it is kept in the file, as `_use_wal` leaves every store), then the
    file synced to disk, before anyone can open it under its real name."""
    import sqlite3

    conn = sqlite3.connect(staging)
    try:
        conn.execute("PRAGMA journal_mode=WAL")
    finally:
        conn.close()
    fd = os.open(staging, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _link_into_place(staging: Path, path: Path, label: str) -> None:
    """link(2) refuses an existing target: a database created there meanwhile is kept.
    Where the file system has no hard links, the name is claimed with O_EXCL and the file
    renamed over the (empty) claim."""
    try:
        try:
            os.link(staging, path)
        except OSError as exc:
            if exc.errno not in (errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP):
                raise
            os.close(os.open(path, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644))
            os.replace(staging, path)
        _sync_folder(path.parent)
    except FileExistsError:
        raise UserError(
            "a database was created here while the import ran; nothing was imported (run it again)",
            location=label,
        ) from None
    except OSError as exc:
        raise UserError(
            f"cannot create the database: {exc.strerror or exc}", location=label
        ) from None


def _sync_folder(folder: Path) -> None:
    """The new name survives a power cut too (a folder's entries are synced separately)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems refuse to sync a folder; the file itself is synced
    finally:
        os.close(fd)


def _open(url: str, label: str, create: bool) -> Store:
    engine = _engine(url, label)
    try:
        _ensure_schema(engine, label, create)
    except UserError:
        engine.dispose()
        raise
    except Exception as exc:  # noqa: BLE001  e.g. not a database, permission denied, server down
        engine.dispose()
        if is_db_failure(exc):
            raise db_failure(exc, label) from None
        raise UserError(
            f"cannot open database: {str(exc).splitlines()[0][:200]}", location=label
        ) from None
    return Store(engine, label)


def _engine(url: str, label: str, *, migrating: bool = False) -> Engine:
    try:
        engine = create_engine(url, **_engine_options(url))
    except Exception as exc:  # noqa: BLE001  unknown dialect, bad URL, driver not installed
        raise engine_failure(exc, url, label) from None
    if engine.dialect.name == "sqlite":
        event.listen(engine, "connect", _sqlite_migration_connect if migrating else _sqlite_pragmas)
        if migrating:
            event.listen(engine, "begin", _sqlite_begin_immediate)
    return engine


def _engine_options(url: str) -> dict:
    """libpq drivers: a bounded connect wait (an unreachable host is one line, not a long
    hang), and a pre-ping so a connection the server dropped during a long operator session
    (restart, idle timeout) is replaced instead of failing the next write."""
    scheme = url.split("://", 1)[0]
    if scheme in ("postgresql", "postgres", "postgresql+psycopg", "postgresql+psycopg2"):
        return {"connect_args": {"connect_timeout": PG_CONNECT_TIMEOUT_S}, "pool_pre_ping": True}
    return {}


MIGRATION_BUSY_TIMEOUT_MS = 120_000


def _sqlite_pragmas(dbapi_conn, _record) -> None:
    cur = dbapi_conn.cursor()
    cur.execute("PRAGMA busy_timeout=10000")
    cur.execute("PRAGMA synchronous=FULL")
    cur.execute("PRAGMA foreign_keys=ON")
    cur.close()


def _sqlite_migration_connect(dbapi_conn, record) -> None:
    """SQLAlchemy's pysqlite recipe: turn off the driver's own transaction handling, which
    runs DDL in autocommit (a kill then left tables without their version row); the `begin`
    listener below opens real transactions instead. Only the migration engine does this: on
    ordinary sessions a deferred BEGIN would pin a read snapshot across operator prompts."""
    dbapi_conn.isolation_level = None
    _sqlite_pragmas(dbapi_conn, record)
    # A process opening a new file behind another one's migration waits for that migration
    # (all revisions, in one write transaction), not just for one ordinary write: a busy
    # machine can take longer than the sessions' timeout to run them all.
    dbapi_conn.execute(f"PRAGMA busy_timeout={MIGRATION_BUSY_TIMEOUT_MS}")


def _sqlite_begin_immediate(conn: Connection) -> None:
    """BEGIN IMMEDIATE takes the write lock before the revision is read, so two processes
    opening a new file migrate one after the other instead of both creating the tables."""
    conn.exec_driver_sql("BEGIN IMMEDIATE")


def current_revision(engine: Engine) -> str | None:
    with engine.connect() as conn:
        return st.read_revision(conn)


def _ensure_schema(engine: Engine, label: str, create: bool) -> None:
    """Bring the file to SCHEMA_HEAD one revision per transaction: a kill at any point leaves
    it at the last committed revision, which the next command carries on from."""
    if current_revision(engine) != SCHEMA_HEAD:
        _migrate(engine, label, create)
    if engine.dialect.name == "sqlite":
        _use_wal(engine)


def _use_wal(engine: Engine) -> None:
    """WAL (set once, kept by the file) lets reports read while a run writes. Set only once the
    file is known to be ours: another application's database is left exactly as it was."""
    with engine.connect() as conn:
        if conn.exec_driver_sql("PRAGMA journal_mode").scalar() == "wal":
            return
        try:
            conn.exec_driver_sql("PRAGMA journal_mode=WAL")
        except Exception as exc:
            if "readonly" not in str(exc):  # a read-only file keeps its mode: reads still work
                raise


def _migrate(engine: Engine, label: str, create: bool) -> None:
    migrator = _engine(str(engine.url.render_as_string(hide_password=False)), label, migrating=True)
    try:
        while True:
            with migrator.begin() as conn:
                _lock_for_migration(conn)
                if not _migrate_one_step(conn, label, create):
                    return
    finally:
        migrator.dispose()


def _lock_for_migration(conn: Connection) -> None:
    """PostgreSQL: a transaction-level advisory lock plays SQLite's BEGIN IMMEDIATE, so two
    processes opening a new database migrate one after the other; released at commit."""
    if conn.dialect.name == "postgresql":
        conn.execute(text("SELECT pg_advisory_xact_lock(hashtext(:key))"), {"key": MIGRATION_LOCK})


def _migrate_one_step(conn: Connection, label: str, create: bool) -> bool:
    """Inside one write transaction: read what the file holds, then apply one revision or
    stamp the one it already matches. False once at head."""
    state = st.read_state(conn)
    rev = state.revision
    if rev == SCHEMA_HEAD:
        return False
    if rev is not None and rev not in KNOWN_REVISIONS:
        if not state.tables & st.our_tables():
            raise _not_ours(label, sorted(state.tables))
        raise UserError(
            f"database schema revision {rev} is newer than this evo0-eval knows "
            f"(up to {SCHEMA_HEAD}); upgrade evo0-eval",
            location=label,
        )
    if rev is None:
        return _first_step(conn, state, label, create)
    match = st.matching_revision(state)
    if match is not None and KNOWN_REVISIONS.index(match) > KNOWN_REVISIONS.index(rev):
        _stamp(conn, match)  # an older build applied this DDL but lost its version row
    else:
        _upgrade_to(conn, KNOWN_REVISIONS[KNOWN_REVISIONS.index(rev) + 1])
    return True


def _first_step(conn: Connection, state, label: str, create: bool) -> bool:
    foreign = st.foreign_tables(state)
    if foreign:
        raise _not_ours(label, foreign)
    if not state.tables:
        if not create:
            raise UserError(
                "no evo0-eval database here (run `evo0-eval run` first, or pass --db)",
                location=label,
            )
        _upgrade_to(conn, KNOWN_REVISIONS[0])
        return True
    match = st.matching_revision(state)
    if match is None:
        raise _half_migrated(conn, state, label)
    _stamp(conn, match)  # tables of a complete revision, its version row lost: record it
    return True


def _upgrade_to(conn: Connection, revision: str) -> None:
    from alembic import command

    command.upgrade(alembic_config(conn), revision)


def _stamp(conn: Connection, revision: str) -> None:
    from alembic import command

    command.stamp(alembic_config(conn), revision)


def _not_ours(label: str, tables: list[str]) -> UserError:
    return UserError(
        f"not an evo0-eval database: it holds another application's tables "
        f"({st.short_list(tables)}); evo0-eval adds no tables to it: pass --db with a new file",
        location=label,
    )


def _half_migrated(conn: Connection, state, label: str) -> UserError:
    if st.has_rows(conn, state.tables):
        fix = "it holds data: restore it from a backup, or pass --db with a new file"
    else:
        fix = f"it holds no trials: delete {label} (with its -wal and -shm files) and run again"
    return UserError(
        f"half-migrated evo0-eval database: tables {st.short_list(sorted(state.tables))} exist "
        f"but match no schema revision and none is recorded (a first run interrupted under an "
        f"older evo0-eval); {fix}",
        location=label,
    )
