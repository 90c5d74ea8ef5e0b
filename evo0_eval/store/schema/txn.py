"""Write transactions that no other writer interleaves with. SQLite has one writer at a
time, taken up front by `BEGIN IMMEDIATE`; PostgreSQL plays that with a transaction-level
advisory lock, held in its exclusive form by campaign creation, the campaign lock and seq
shifts, and in its shared form by station claims (which may run side by side)."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from datetime import datetime

from sqlalchemy import event, text
from sqlalchemy.orm import Session


def db_now(session: Session) -> datetime:
    """The database's clock, UTC and naive like every stored time. Leases and claims are
    judged and extended by it, never by the host's: stations on hosts whose clocks disagree
    (one 2 minutes fast) then still agree on which lease is live. PostgreSQL's
    `clock_timestamp()`, not `now()`, which stops at the start of a transaction that may
    have waited for a lock."""
    if session.get_bind().dialect.name == "postgresql":
        return session.scalar(
            text("SELECT CAST(clock_timestamp() AT TIME ZONE 'UTC' AS timestamp)")
        )
    raw = session.scalar(text("SELECT strftime('%Y-%m-%d %H:%M:%f', 'now')"))
    return datetime.fromisoformat(raw)


def lock_writers(session: Session, *, shared: bool = False) -> None:
    """PostgreSQL: take the writers' advisory lock until this transaction ends. SQLite: a
    write already excludes every other writer, so nothing to do."""
    if session.get_bind().dialect.name == "postgresql":
        lock = "pg_advisory_xact_lock_shared" if shared else "pg_advisory_xact_lock"
        session.execute(text(f"SELECT {lock}(hashtext('evo0-eval:campaigns'))"))


@contextmanager
def serialized_write(session: Session, *, shared: bool = False) -> Iterator[None]:
    """One write transaction that no other writer interleaves with, from its first read:
    SQLite `BEGIN IMMEDIATE` takes the write lock up front (waiting out the busy timeout);
    on PostgreSQL the advisory lock does the same (`shared`: see the module docstring).
    Commits at the end."""
    session.commit()  # the DBAPI connection must not be inside a transaction already
    conn = session.connection()
    if conn.dialect.name == "sqlite":
        conn.exec_driver_sql("BEGIN IMMEDIATE")
    lock_writers(session, shared=shared)
    try:
        yield
        session.commit()
    except BaseException:
        session.rollback()
        raise


@contextmanager
def one_transaction(session: Session) -> Iterator[None]:
    """The store writes inside commit once, together, at the end: each write's own
    `session.commit()` only flushes meanwhile, so an operator action (an outcome, the
    stopping decisions it changes, the campaign's finish) is stored whole or not at all.
    Any exception rolls the whole action back. Not around `serialized_write` (station
    claims), which needs a transaction of its own."""
    session.flush()
    setattr(session, "commit", session.flush)  # noqa: B010 - the instance's, for this block
    try:
        yield
    except BaseException:
        del session.commit
        session.rollback()
        raise
    del session.commit
    session.commit()


def unsynced(session: Session) -> None:
    """This write transaction's commit need not wait for the disk: it is atomic and visible
    to every reader at once, and a crash of the process keeps it, but a power loss may lose
    it until the next synced commit, whose flush of the log (WAL order) makes it durable too.
    For a mark that may be lost without losing a result (a rollout's `start`: the trial
    stays pending and is started again); the score after it is synced as every write is.
    SQLite sets the level before its transaction begins (else nothing is relaxed),
    PostgreSQL for this transaction only."""
    conn = session.connection()
    if conn.dialect.name == "postgresql":
        conn.exec_driver_sql("SET LOCAL synchronous_commit TO OFF")
        return
    raw = conn.connection.dbapi_connection
    if conn.dialect.name != "sqlite" or raw is None or raw.in_transaction:
        return
    raw.execute("PRAGMA synchronous=NORMAL")

    def synced(*_) -> None:
        if not raw.in_transaction:  # the connection's every later commit is synced again
            raw.execute("PRAGMA synchronous=FULL")

    event.listen(session, "after_commit", synced, once=True)
    event.listen(session, "after_rollback", synced, once=True)
