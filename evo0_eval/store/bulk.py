"""One-transaction bulk insert of an imported campaign (campaign, trials, outcomes, stages,
one audit event): all of it commits, or none of it. Beside `repo.py`, this is the store's only
other writer of trials; `transfer.importer` checks the rows and hands them here as
`ImportedTrial`s.

Rows go in as plain tuples through the driver itself, inside the session's transaction:
SQLite's `executemany`, PostgreSQL's `COPY` (SQLAlchemy's per-row parameter processing cost
more than the inserts). Ids are assigned up front (the transaction holds SQLite's write lock,
and on PostgreSQL an EXCLUSIVE lock on trials and outcomes, so no one else can take them; the
id sequences are moved past them before commit), so each trial goes in already pointing at
its outcome, with the outcome cache of migrations 0006/0007 filled: no second pass over the trials.
The trial -> outcome reference is a cycle: PostgreSQL checks both sides at the end of one
statement that inserts both (`_pg_insert`); SQLite would re-scan the unindexed referencing columns for every row
while any reference is pending, so its foreign-key checks are off for the one transaction
(the ids are consistent by construction; tests run `PRAGMA foreign_key_check`).
"""

from __future__ import annotations

import json
import random
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime

from sqlalchemy import func, select, text
from sqlalchemy.orm import Session

from evo0_eval.protocol.loader import LoadedProtocol
from evo0_eval.protocol.schema import CellKey
from evo0_eval.schedule.planner import CodeDrawer
from evo0_eval.scoring import Outcome
from evo0_eval.store import models as m
from evo0_eval.store.repo import pinned_campaign, utcnow

DRAWN_CODES_MAX = 100_000  # blinding codes are 4 characters: enough for this many trials


@dataclass(frozen=True, slots=True)
class ImportedTrial:
    """One checked row of an import file: what a trial, its outcome and stages are made of."""

    line: int
    task: str
    condition: str | None
    level: str | None
    initial: str
    initial_index: int
    policy: str
    code: str | None
    status: str
    outcome: Outcome | None
    operator: str
    started_at: datetime | None
    ended_at: datetime | None
    binding: str | None
    artifact: str | None
    invalid_reason: str | None
    initial_given: bool = True  # False: the row named no initial condition (row order chose)
    station: str | None = None  # the station that scored it (several-station campaigns)


def _codes(trials: list[ImportedTrial], seed: int) -> Iterator[str]:
    drawer = CodeDrawer(random.Random(f"{seed}:import"), {t.code for t in trials if t.code})
    for seq, t in enumerate(trials):
        if t.code:
            yield t.code
        else:
            yield drawer.draw() if len(trials) <= DRAWN_CODES_MAX else f"I{seq:x}"


TRIAL_COLUMNS = ("id", "campaign_id", "seq", "task", "condition", "level", "initial",
                 "initial_index", "policy", "code", "pair", "status", "replaces_id",
                 "outcome_id", "binding", "artifact", "invalid_reason", "success", "score",
                 "operator", "started_at", "ended_at", "tags", "stages")
OUTCOME_COLUMNS = ("id", "trial_id", "version", "success", "score", "tags", "notes",
                   "operator", "started_at", "ended_at", "recorded_at", "reason", "extra",
                   "station")
STAGE_COLUMNS = ("outcome_id", "position", "stage", "passed")


def insert_campaign(session: Session, loaded: LoadedProtocol, trials: list[ImportedTrial],
                    source: str, operator: str = "import") -> m.Campaign:
    protocol = loaded.protocol
    dialect = session.get_bind().dialect.name
    now = utcnow()
    with _sqlite_foreign_keys_off(session, dialect == "sqlite"):
        camp = pinned_campaign(loaded, seed=protocol.seed, backend="import", created_at=now)
        camp.finished_at = now if all(t.status != m.PENDING for t in trials) else None
        session.add(camp)
        session.flush()
        _lock_id_ranges(session)
        trial_id = (session.scalar(select(func.max(m.Trial.id))) or 0) + 1
        outcome_id = (session.scalar(select(func.max(m.Outcome.id))) or 0) + 1
        stage_names = {c.key: list(c.score.stage_names()) for c in protocol.cells()
                       if c.score.stage_names()}
        time = _sqlite_time if dialect == "sqlite" else _same_time
        tables = (("trials", TRIAL_COLUMNS,
                   _trial_rows(camp.id, trials, trial_id, outcome_id, protocol.seed, time,
                               stage_names)),
                  ("outcomes", OUTCOME_COLUMNS, _outcome_rows(trials, trial_id, outcome_id,
                                                              time(now), time)),
                  ("outcome_stages", STAGE_COLUMNS, _stage_rows(trials, outcome_id,
                                                                stage_names)))
        dbapi = session.connection().connection.driver_connection
        with _as_sqlalchemy_errors(session):
            (_pg_insert if dialect == "postgresql" else _sqlite_insert)(dbapi, tables)
        _advance_sequences(session)
        _analyze(session)
        session.add(m.Event(campaign_id=camp.id, trial_id=None, kind="import",
                            operator=operator, at=now,
                            payload={"source": source, "trials": len(trials),
                                     "sha256": loaded.sha256,
                                     "initials_recorded": all(t.initial_given
                                                              for t in trials)}))
        session.commit()
    return camp


@contextmanager
def _as_sqlalchemy_errors(session: Session) -> Iterator[None]:
    """The driver's own errors (a full disk, a value the server refuses) as SQLAlchemy
    raises them, so that the store turns them into one line as for any other write."""
    from sqlalchemy.exc import DBAPIError

    base = session.get_bind().dialect.loaded_dbapi.Error
    try:
        yield
    except base as exc:
        raise DBAPIError.instance(None, None, exc, base) from None


@contextmanager
def _sqlite_foreign_keys_off(session: Session, sqlite: bool) -> Iterator[None]:
    """SQLite: foreign-key checks off for this session's next transaction, on again after
    it, committed or not. The pragma is ignored inside an open transaction: read back, and
    where it did not take the checks are deferred to the commit instead (slower, as right)."""
    if not sqlite:
        yield
        return
    conn = session.connection()
    conn.exec_driver_sql("PRAGMA foreign_keys=OFF")
    if conn.exec_driver_sql("PRAGMA foreign_keys").scalar():
        conn.exec_driver_sql("PRAGMA defer_foreign_keys=ON")
    try:
        yield
    except BaseException:
        session.rollback()  # the pragma below needs no transaction open
        raise
    finally:
        _foreign_keys_on(session)


def _foreign_keys_on(session: Session) -> None:
    """Checks back on; a connection where that fails is discarded, never pooled without."""
    conn = session.connection()
    try:
        conn.exec_driver_sql("PRAGMA foreign_keys=ON")
    except Exception:  # noqa: BLE001 - the error that brought us here is the one to report
        conn.invalidate()


def _sqlite_insert(dbapi, tables) -> None:
    for table, columns, rows in tables:  # table and column names are ours
        cur = dbapi.cursor()
        try:
            cur.executemany(f"INSERT INTO {table} ({', '.join(columns)}) "
                            f"VALUES ({', '.join('?' * len(columns))})", rows)
        finally:
            cur.close()


def _pg_insert(dbapi, tables) -> None:
    """COPY, PostgreSQL's fast path. Trials and outcomes reference each other and the
    constraints are checked at the end of each statement, so both are copied into
    temporary tables and moved by ONE statement (a data-modifying WITH); stages follow."""
    (trials, trial_cols, trial_rows), (outcomes, outcome_cols, outcome_rows), stages = tables
    with dbapi.cursor() as cur:
        for table, columns, rows in ((trials, trial_cols, trial_rows),
                                     (outcomes, outcome_cols, outcome_rows)):
            cur.execute(f"CREATE TEMPORARY TABLE import_{table} (LIKE {table}) ON COMMIT DROP")
            _copy(cur, f"import_{table}", columns, rows)
        t, o = ", ".join(trial_cols), ", ".join(outcome_cols)
        cur.execute(f"WITH moved AS (INSERT INTO {trials} ({t}) SELECT {t} FROM import_{trials}) "
                    f"INSERT INTO {outcomes} ({o}) SELECT {o} FROM import_{outcomes}")
        _copy(cur, *stages)


def _copy(cur, table: str, columns: tuple[str, ...], rows: Iterator[tuple]) -> None:
    with cur.copy(f"COPY {table} ({', '.join(columns)}) FROM STDIN") as copy:
        for row in rows:
            copy.write_row(row)


def _sqlite_time(value: datetime | None) -> str | None:
    """A datetime as SQLAlchemy stores it in SQLite (microseconds always written), so the
    rows read back exactly as ORM-written ones do."""
    if value is None:
        return None
    return "%04d-%02d-%02d %02d:%02d:%02d.%06d" % (
        value.year, value.month, value.day, value.hour, value.minute, value.second,
        value.microsecond)


def _same_time(value: datetime | None) -> datetime | None:
    return value


_PRESET_IDS = ("trials", "outcomes")  # tables whose ids this module assigns itself


def _lock_id_ranges(session: Session) -> None:
    """PostgreSQL: until commit, nobody else inserts trials or outcomes (readers go on), so
    the max(id) read next stays the max. SQLite's write lock already guarantees that."""
    if session.get_bind().dialect.name == "postgresql":
        session.execute(text(f"LOCK TABLE {', '.join(_PRESET_IDS)} IN EXCLUSIVE MODE"))


def _advance_sequences(session: Session) -> None:
    """PostgreSQL ids come from sequences, which explicit ids do not move: set each past the
    ids just inserted, or the next ordinary insert would collide with them."""
    if session.get_bind().dialect.name != "postgresql":
        return
    for table in _PRESET_IDS:  # names are ours, not user input
        session.execute(text(
            f"SELECT setval(pg_get_serial_sequence('{table}', 'id'), "
            f"(SELECT COALESCE(MAX(id), 0) + 1 FROM {table}), false)"))


def _analyze(session: Session) -> None:
    """PostgreSQL: fresh planner statistics for the tables just filled. Until autovacuum
    gets to them the planner guesses a few rows and sorts the whole campaign for the
    report's GROUP BY (measured at 200k trials: 0.42 s, 0.13 s after ANALYZE)."""
    if session.get_bind().dialect.name == "postgresql":
        session.execute(text("ANALYZE trials, outcomes, outcome_stages"))


def _trial_rows(campaign_id: int, trials: list[ImportedTrial], trial_id: int,
                outcome_id: int, seed: int, time,
                stage_names: dict[tuple, list[str]]) -> Iterator[tuple]:
    """Trial tuples in TRIAL_COLUMNS order. Outcome ids go, in order, to the trials that
    have one (as `_outcome_rows` numbers them); pairs number the (cell, initial condition)
    blocks in order of first appearance; a trial after an invalid one of the same cell,
    policy and initial condition is its replacement."""
    pairs: dict[tuple, int] = {}
    invalid: dict[tuple, int] = {}  # the latest invalid trial per (cell, policy, initial)
    oid = outcome_id
    for seq, (t, code) in enumerate(zip(trials, _codes(trials, seed))):
        pair = pairs.setdefault((t.task, t.condition, t.level, t.initial_index), len(pairs))
        tid = trial_id + seq
        key = (t.task, t.condition, t.level, t.policy, t.initial_index)
        replaces = invalid.pop(key, None)
        if t.status == m.INVALID:
            invalid[key] = tid
        reason = t.invalid_reason if t.status == m.INVALID else None
        o = t.outcome
        if o is None:
            yield (tid, campaign_id, seq, t.task, t.condition, t.level, t.initial,
                   t.initial_index, t.policy, code, pair, t.status, replaces, None, t.binding,
                   t.artifact, reason, None, None, None, None, None, None, None)
            continue
        yield (tid, campaign_id, seq, t.task, t.condition, t.level, t.initial,
               t.initial_index, t.policy, code, pair, t.status, replaces, oid, t.binding,
               t.artifact, reason, o.success, o.score, t.operator, time(t.started_at),
               time(t.ended_at), m.tags_text(o.tags),
               None if o.stages is None else m.stages_text(
                   list(zip(stage_names[CellKey.of(t)], o.stages))))
        oid += 1


_EMPTY_LIST, _EMPTY_DICT = json.dumps([]), json.dumps({})  # as SQLAlchemy's JSON writes them


def _outcome_rows(trials: list[ImportedTrial], trial_id: int, outcome_id: int, now,
                  time) -> Iterator[tuple]:
    oid = outcome_id
    for seq, t in enumerate(trials):
        o = t.outcome
        if o is None:
            continue
        yield (oid, trial_id + seq, 1, o.success, o.score,
               json.dumps(list(o.tags)) if o.tags else _EMPTY_LIST, o.notes, t.operator,
               time(t.started_at), time(t.ended_at), now, None,
               json.dumps(dict(o.extra)) if o.extra else _EMPTY_DICT, t.station)
        oid += 1


def _stage_rows(trials: list[ImportedTrial], outcome_id: int,
                stage_names: dict[tuple, list[str]]) -> Iterator[tuple]:
    oid = outcome_id
    for t in trials:
        o = t.outcome
        if o is None:
            continue
        if o.stages is not None:
            names = stage_names[CellKey.of(t)]
            for pos, passed in enumerate(o.stages):
                yield (oid, pos, names[pos], passed)
        oid += 1
