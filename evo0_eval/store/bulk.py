"""One-transaction bulk insert of an imported campaign (campaign, trials, outcomes, stages,
one audit event): all of it commits, or none of it. Beside `repo.py`, this is the store's only
other writer of trials; `transfer.importer` checks the rows and hands them here as one
`ImportBatch` (the trials' few shapes, and per trial its shape, initial condition, code and
times as columns).

The rows go in without a per-trial Python object or bound parameter (`store.bulk_sql`):
the columns are staged in temporary tables and moved by INSERT ... SELECT, inside the
session's transaction. Ids are assigned up front (the transaction holds SQLite's write lock,
and on PostgreSQL an EXCLUSIVE lock on trials and outcomes, so no one else can take them; the
id sequences are moved past them before commit): trial seq i gets id trial0 + i and, when it
is scored, outcome id outcome0 + i (so outcome ids skip the unscored trials), and each trial
goes in already pointing at its outcome, with the outcome caches (migrations 0006, 0007)
filled.
The trial -> outcome reference is a cycle: PostgreSQL checks both sides at the end of one
statement that inserts both; SQLite would re-scan the unindexed referencing columns for every
row while any reference is pending, so its foreign-key checks are off for the one transaction
(the ids are consistent by construction; tests run `PRAGMA foreign_key_check`).
"""

from __future__ import annotations

import json
import random
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext
from datetime import datetime

from sqlalchemy import func, select, text
from sqlalchemy.orm import Session

from evo0_eval.protocol.loader import LoadedProtocol
from evo0_eval.protocol.schema import Protocol
from evo0_eval.schedule.planner import CodeDrawer
from evo0_eval.store import models as m
from evo0_eval.store.bulk_sql import (
    INDEX_BITS, LABEL_STRIDE, PAIR_BITS, SHAPE_COLUMNS, SHAPE_SHIFT, Transport, moves,
)
from evo0_eval.store.imported import ImportBatch, TrialShape
from evo0_eval.store.repo import pinned_campaign, utcnow

DRAWN_CODES_MAX = 100_000  # blinding codes are 4 characters: enough for this many trials
IMPORTED_TABLES = ("trials", "outcomes", "outcome_stages")
_EMPTY_LIST, _EMPTY_DICT = json.dumps([]), json.dumps({})  # as SQLAlchemy's JSON writes them


def insert_campaign(session: Session, loaded: LoadedProtocol, batch: ImportBatch,
                    source: str, operator: str = "import") -> m.Campaign:
    protocol = loaded.protocol
    dialect = session.get_bind().dialect.name
    now = utcnow()
    with _sqlite_foreign_keys_off(session, dialect == "sqlite"):
        camp = pinned_campaign(loaded, seed=protocol.seed, backend="import", created_at=now)
        pending = any(batch.shapes[i].status == m.PENDING for i in set(batch.shape))
        camp.finished_at = None if pending else now
        session.add(camp)
        session.flush()
        _lock_id_ranges(session)
        trial0 = (session.scalar(select(func.max(m.Trial.id))) or 0) + 1
        outcome0 = (session.scalar(select(func.max(m.Outcome.id))) or 0) + 1
        dbapi = session.connection().connection.driver_connection
        with _as_sqlalchemy_errors(session):
            t = Transport(dbapi, dialect)
            staged = _stage(t, protocol, batch)
            recorded = now if t.pg else _sqlite_time(now)
            rebuild = t.pg and len(batch) >= trial0 - 1  # at least as many as are there
            with t.checks_rebuilt(IMPORTED_TABLES) if rebuild else nullcontext():
                for sql in moves(t, camp.id, trial0, outcome0, staged):
                    t.execute(sql, (recorded,) if "?" in sql else ())
            t.drop()
        _advance_sequences(session)
        _analyze(session)
        session.add(m.Event(campaign_id=camp.id, trial_id=None, kind="import",
                            operator=operator, at=now,
                            payload={"source": source, "trials": len(batch),
                                     "sha256": loaded.sha256,
                                     "initials_recorded": batch.initials_recorded}))
        session.commit()
    return camp


def _stage(t: Transport, protocol: Protocol, batch: ImportBatch) -> set[str]:
    """The temporary tables, filled: shapes, labels and stages as rows (a few), the
    per-trial columns whole. Returns the optional columns that have values."""
    t.create()
    tasks = {task.id: no for no, task in enumerate(protocol.tasks)}
    t.rows("import_shapes", [c[0] for c in SHAPE_COLUMNS],
           [_shape_row(i, tasks[sh.task], sh) for i, sh in enumerate(batch.shapes)])
    t.rows("import_labels", ("id", "label"),
           [(tasks[task.id] * LABEL_STRIDE + i, label) for task in protocol.tasks
            for i, label in enumerate(task.initial_labels())])
    t.rows("import_stages", ("shape", "position", "stage", "passed"),
           [(i, pos, sh.stage_names[pos], passed) for i, sh in enumerate(batch.shapes)
            if sh.outcome is not None and sh.outcome.stages is not None
            for pos, passed in enumerate(sh.outcome.stages)])
    t.column("import_rows", _packed(batch))
    optional = {"code": _codes(batch, protocol.seed), "replaces": _replaces(batch),
                "started_at": batch.started_at and list(map(_sqlite_time, batch.started_at)),
                "ended_at": batch.ended_at and list(map(_sqlite_time, batch.ended_at))}
    for name, values in optional.items():
        if values is not None:
            t.column(f"import_{name}", values)
    return {name for name, values in optional.items() if values is not None}


def _shape_row(i: int, task_no: int, sh: TrialShape) -> tuple:
    """A shape in SHAPE_COLUMNS order; the trial cache columns (cached_*, the times) hold
    what `Trial.set_current` would write: NULL for a trial without an outcome."""
    o = sh.outcome
    if o is None:
        return (i, task_no, sh.task, sh.condition, sh.level, sh.policy, sh.status, 0, None,
                None, None, None, sh.operator, None, None, sh.binding, sh.artifact,
                sh.invalid_reason, None, None, None)
    stages = None if o.stages is None else list(zip(sh.stage_names, o.stages))
    return (i, task_no, sh.task, sh.condition, sh.level, sh.policy, sh.status, 1, o.success,
            o.score, json.dumps(list(o.tags)) if o.tags else _EMPTY_LIST, o.notes,
            sh.operator, sh.operator, sh.station, sh.binding, sh.artifact, sh.invalid_reason,
            json.dumps(dict(o.extra)) if o.extra else _EMPTY_DICT, m.tags_text(o.tags),
            m.stages_text(stages))


def _packed(batch: ImportBatch) -> list[int]:
    """Per trial: shape, pair and initial index as one integer (see `store.bulk_sql`).
    Pairs number the (cell, initial condition) blocks in order of first appearance."""
    cells: dict[tuple, int] = {}
    cell_of = [cells.setdefault((sh.task, sh.condition, sh.level), len(cells))
               for sh in batch.shapes]
    if len(batch.shapes) >= 1 << PAIR_BITS or max(batch.initial_index) >= LABEL_STRIDE:
        raise ValueError("an import past the bulk insert's limits")  # the importer's are lower
    pairs: dict[int, int] = {}
    return [(s << SHAPE_SHIFT) | (pairs.setdefault(cell_of[s] * LABEL_STRIDE + i, len(pairs))
                                  << INDEX_BITS) | i
            for s, i in zip(batch.shape, batch.initial_index)]


def _codes(batch: ImportBatch, seed: int) -> list[str | None] | None:
    """Display codes: the file's, else drawn (small imports), else None: the database
    writes I + hex(seq) (a big import would run out of 4-character codes)."""
    given = batch.code
    if len(batch) > DRAWN_CODES_MAX:
        return None if given is None else [c or f"I{seq:x}" for seq, c in enumerate(given)]
    drawer = CodeDrawer(random.Random(f"{seed}:import"), {c for c in given or () if c})
    if given is None:
        return [drawer.draw() for _ in range(len(batch))]
    return [c or drawer.draw() for c in given]


def _replaces(batch: ImportBatch) -> list[int | None] | None:
    """A trial after an invalid one of the same cell, policy and initial condition is its
    replacement: per trial, the seq it replaces (None: none); None when none was invalid."""
    invalid = {i for i, sh in enumerate(batch.shapes) if sh.status == m.INVALID}
    if not invalid.intersection(batch.shape):
        return None
    latest: dict[tuple, int] = {}  # the latest invalid trial per (cell, policy, initial)
    out: list[int | None] = []
    for seq, (s, i) in enumerate(zip(batch.shape, batch.initial_index)):
        sh = batch.shapes[s]
        key = (sh.task, sh.condition, sh.level, sh.policy, i)
        out.append(latest.pop(key, None))
        if s in invalid:
            latest[key] = seq
    return out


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


def _sqlite_time(value: datetime | None) -> str | None:
    """A datetime as SQLAlchemy stores it in SQLite (microseconds always written), so the
    rows read back exactly as ORM-written ones do."""
    if value is None:
        return None
    return "%04d-%02d-%02d %02d:%02d:%02d.%06d" % (
        value.year, value.month, value.day, value.hour, value.minute, value.second,
        value.microsecond)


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
