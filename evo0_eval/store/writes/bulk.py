"""One-transaction bulk insert of an imported campaign (campaign, trials, outcomes, stages,
one audit event): all of it commits, or none of it. Beside `lifecycle` and `invalidation`, this is the store's only
other writer of trials; `transfer.importer` checks the rows as `ImportBatch` pieces (the
trials' few shapes, and per trial its shape, initial condition, code and times as columns),
`store.writes.bulk_pieces` turns each into JSON columns, and each piece is moved here as it comes
(a streamed import checks the next piece meanwhile, `transfer.loading`).

The rows go in without a per-trial Python object or bound parameter (`store.writes.bulk_sql`):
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

from collections.abc import Iterable, Iterator
from contextlib import contextmanager, nullcontext

from sqlalchemy import func, select, text
from sqlalchemy.orm import Session

from evo0_eval.protocol.loader import LoadedProtocol
from evo0_eval.store.schema import models as m
from evo0_eval.store.writes.bulk_pieces import StagedPiece, sqlite_time, staged_pieces
from evo0_eval.store.writes.bulk_sql import (
    LABEL_COLUMNS,
    LABEL_STRIDE,
    SHAPE_COLUMNS,
    STAGE_COLUMNS,
    Transport,
    moves,
)
from evo0_eval.store.writes.imported import ImportBatch
from evo0_eval.store.writes.journal import utcnow
from evo0_eval.store.writes.lifecycle import pinned_campaign

IMPORTED_TABLES = ("trials", "outcomes", "outcome_stages")


def insert_campaign(
    session: Session,
    loaded: LoadedProtocol,
    batch: ImportBatch,
    source: str,
    operator: str = "import",
) -> m.Campaign:
    pieces = staged_pieces(loaded.protocol, [batch], len(batch))
    return insert_pieces(session, loaded, pieces, len(batch), source, operator)


def insert_pieces(
    session: Session,
    loaded: LoadedProtocol,
    pieces: Iterable[StagedPiece],
    expected: int,
    source: str,
    operator: str = "import",
) -> m.Campaign:
    """One campaign from the staged pieces of one file (`store.writes.bulk_pieces`), each moved
    as it comes, so the caller may still be checking the next. `expected` (the file's
    rows) decides whether PostgreSQL rebuilds the indexes. An exception from `pieces`
    rolls everything back."""
    dialect = session.get_bind().dialect.name
    with _sqlite_foreign_keys_off(session, dialect == "sqlite"):
        writer = _Writer(session, loaded, expected)
        with _as_sqlalchemy_errors(session):
            writer.create()
            with writer.t.checks_rebuilt(IMPORTED_TABLES) if writer.rebuild else nullcontext():
                for piece in pieces:
                    writer.add(piece)
            writer.t.drop()
        return writer.finish(source, operator)


class _Writer:
    """The open import: its campaign, id ranges and staging tables."""

    def __init__(self, session: Session, loaded: LoadedProtocol, expected: int):
        self.session, self.loaded = session, loaded
        self.now = utcnow()
        self.camp = pinned_campaign(
            loaded, seed=loaded.protocol.seed, backend="import", created_at=self.now
        )
        session.add(self.camp)
        session.flush()
        _lock_id_ranges(session)
        self.trial0 = (session.scalar(select(func.max(m.Trial.id))) or 0) + 1
        self.outcome0 = (session.scalar(select(func.max(m.Outcome.id))) or 0) + 1
        self.t = Transport(
            session.connection().connection.driver_connection, session.get_bind().dialect.name
        )
        self.rebuild = self.t.pg and expected >= self.trial0 - 1  # as many as are there
        self.recorded = self.now if self.t.pg else sqlite_time(self.now)
        self.trials, self.pending, self.initials_recorded = 0, False, True
        self.kept = 0  # trials that are not invalid: each a planned (cell, policy, initial)

    def create(self) -> None:
        """The staging tables, and the initial-condition labels every piece joins with."""
        self.t.create()
        self.t.rows(
            "import_labels",
            LABEL_COLUMNS,
            [
                (no * LABEL_STRIDE + i, label)
                for no, task in enumerate(self.loaded.protocol.tasks)
                for i, label in enumerate(task.initial_labels())
            ],
        )

    def add(self, piece: StagedPiece) -> None:
        self.t.rows("import_shapes", SHAPE_COLUMNS, piece.shape_rows)
        self.t.rows("import_stages", STAGE_COLUMNS, piece.stage_rows)
        self.t.clear()
        for name, values in piece.columns.items():
            self.t.column(f"import_{name}", values, piece.seq0)
        staged = set(piece.columns) - {"rows"}
        for sql in moves(self.t, self.camp.id, self.trial0, self.outcome0, staged):
            self.t.execute(sql, (self.recorded,) if "?" in sql else ())
        self.trials += piece.size
        self.kept += piece.size - piece.invalid
        self.pending = self.pending or piece.pending
        self.initials_recorded = self.initials_recorded and piece.initials_recorded

    def finish(self, source: str, operator: str) -> m.Campaign:
        self.camp.finished_at = None if self.pending else self.now
        _advance_sequences(self.session)
        _analyze(self.session)
        self.session.add(
            m.Event(
                campaign_id=self.camp.id,
                trial_id=None,
                kind="import",
                operator=operator,
                at=self.now,
                payload={
                    "source": source,
                    "trials": self.trials,
                    "sha256": self.loaded.sha256,
                    "initials_recorded": self.initials_recorded,
                    "plan_complete": self.kept >= self._planned(),
                },
            )
        )
        self.session.commit()
        return self.camp

    def _planned(self) -> int:
        """Trials the plan has. Each planned (cell, policy, initial) is one valid or
        skipped or pending row at most (the importer's check), so a file with this many
        rows besides its invalid ones holds the whole plan: an exported campaign's does."""
        protocol = self.loaded.protocol
        return sum(c.task.trials for c in protocol.cells()) * len(protocol.policies.all)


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
        session.execute(
            text(
                f"SELECT setval(pg_get_serial_sequence('{table}', 'id'), "
                f"(SELECT COALESCE(MAX(id), 0) + 1 FROM {table}), false)"
            )
        )


def _analyze(session: Session) -> None:
    """PostgreSQL: fresh planner statistics for the tables just filled. Until autovacuum
    gets to them the planner guesses a few rows and sorts the whole campaign for the
    report's GROUP BY (several times slower than after ANALYZE; docs/performance.md)."""
    if session.get_bind().dialect.name == "postgresql":
        session.execute(text("ANALYZE trials, outcomes, outcome_stages"))
