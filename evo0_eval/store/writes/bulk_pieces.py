"""The pure half of the bulk import: checked pieces of a file made ready for the database.

Everything here is Python work on the pieces (shape rows, the packed per-trial integers,
codes, replacements, each per-trial column as one JSON text) and needs nothing from the
database, so a streamed import runs it in the checking thread: the thread that talks to
the database then spends its time in the database's C code, with the GIL released
(`transfer.loading`). The statements that read these texts are in `store.writes.bulk_sql`.
"""

from __future__ import annotations

import json
import random
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from datetime import datetime
from typing import Any

from evo0_eval.protocol.cellkey import CellKey
from evo0_eval.protocol.schema import Protocol
from evo0_eval.schedule.planner import CodeDrawer
from evo0_eval.store.schema import models as m
from evo0_eval.store.writes.bulk_sql import INDEX_BITS, LABEL_STRIDE, PAIR_BITS, SHAPE_SHIFT
from evo0_eval.store.writes.imported import ImportBatch, TrialShape

DRAWN_CODES_MAX = 100_000  # blinding codes are 4 characters: enough for this many trials
_EMPTY_LIST, _EMPTY_DICT = json.dumps([]), json.dumps({})  # as SQLAlchemy's JSON writes them


@dataclass
class StagedPiece:
    """One piece, ready to stage: the rows of the shapes no earlier piece used, and each
    per-trial column ("rows": the packed integers; "code", "replaces", "started_at",
    "ended_at" where the piece has values) as a JSON array whose item i is trial seq0 + i."""

    seq0: int
    size: int
    shape_rows: list[tuple] = field(default_factory=list)
    stage_rows: list[tuple] = field(default_factory=list)
    columns: dict[str, str] = field(default_factory=dict)
    pending: bool = False
    initials_recorded: bool = True
    invalid: int = 0  # trials of the piece with status invalid


def staged_pieces(
    protocol: Protocol, chunks: Iterable[ImportBatch], expected: int
) -> Iterator[StagedPiece]:
    """The pieces of one file, in order. `expected` (the file's rows) decides up front what
    the whole file decides: at most DRAWN_CODES_MAX rows get drawn display codes, which must
    avoid every code the file gives, so such a file is joined into one piece first."""
    if expected <= DRAWN_CODES_MAX:
        chunks = [ImportBatch.joined(list(chunks))]
    preparer = _Preparer(protocol, draw_codes=expected <= DRAWN_CODES_MAX)
    for batch in chunks:
        yield preparer.piece(batch)


class _Preparer:
    """What the pieces so far decide for the next: seq numbers, the shapes already staged,
    pair numbers and the invalid trials still waiting for their replacement."""

    def __init__(self, protocol: Protocol, *, draw_codes: bool):
        self.seed, self.draw_codes = protocol.seed, draw_codes
        self.tasks = {task.id: no for no, task in enumerate(protocol.tasks)}
        self.seq = self.shapes = 0
        self.packer, self.replacer = _Packer(), _Replacer()

    def piece(self, batch: ImportBatch) -> StagedPiece:
        new = list(enumerate(batch.shapes))[self.shapes :]
        self.shapes = len(batch.shapes)
        piece = StagedPiece(
            self.seq,
            len(batch),
            shape_rows=[_shape_row(i, self.tasks[sh.task], sh) for i, sh in new],
            stage_rows=[
                (i, pos, sh.stage_names[pos], passed)
                for i, sh in new
                if sh.outcome is not None and sh.outcome.stages is not None
                for pos, passed in enumerate(sh.outcome.stages)
            ],
            pending=any(batch.shapes[i].status == m.PENDING for i in set(batch.shape)),
            invalid=sum(batch.shapes[i].status == m.INVALID for i in batch.shape),
            initials_recorded=batch.initials_recorded,
        )
        codes = _drawn_codes(batch, self.seed) if self.draw_codes else _given_codes(batch, self.seq)
        values: dict[str, Any] = {
            "rows": self.packer.packed(batch),
            "code": codes,
            "replaces": self.replacer.replaces(batch, self.seq),
            "started_at": batch.started_at and list(map(sqlite_time, batch.started_at)),
            "ended_at": batch.ended_at and list(map(sqlite_time, batch.ended_at)),
        }
        piece.columns = {
            name: json.dumps(v, separators=(",", ":"))
            for name, v in values.items()
            if v is not None
        }
        self.seq += len(batch)
        return piece


def _shape_row(i: int, task_no: int, sh: TrialShape) -> tuple:
    """A shape in SHAPE_COLUMNS order; the trial cache columns (cached_*, the times) hold
    what `Trial.set_current` would write: NULL for a trial without an outcome."""
    o = sh.outcome
    if o is None:
        return (
            i,
            task_no,
            sh.task,
            sh.condition,
            sh.level,
            sh.policy,
            sh.status,
            0,
            None,
            None,
            None,
            None,
            sh.operator,
            None,
            None,
            sh.binding,
            sh.artifact,
            sh.invalid_reason,
            None,
            None,
            None,
        )
    stages = None if o.stages is None else list(zip(sh.stage_names, o.stages))
    return (
        i,
        task_no,
        sh.task,
        sh.condition,
        sh.level,
        sh.policy,
        sh.status,
        1,
        o.success,
        o.score,
        json.dumps(list(o.tags)) if o.tags else _EMPTY_LIST,
        o.notes,
        sh.operator,
        sh.operator,
        sh.station,
        sh.binding,
        sh.artifact,
        sh.invalid_reason,
        json.dumps(dict(o.extra)) if o.extra else _EMPTY_DICT,
        m.tags_text(o.tags),
        m.stages_text(stages),
    )


class _Packer:
    """Per trial: shape, pair and initial index as one integer (see `store.writes.bulk_sql`).
    Pairs number the (cell, initial condition) blocks in order of first appearance, over
    all the pieces of the file."""

    def __init__(self) -> None:
        self.cells: dict[CellKey, int] = {}
        self.cell_of: list[int] = []  # per shape
        self.pairs: dict[int, int] = {}

    def packed(self, batch: ImportBatch) -> list[int]:
        for sh in batch.shapes[len(self.cell_of) :]:
            self.cell_of.append(self.cells.setdefault(CellKey.of(sh), len(self.cells)))
        if len(batch.shapes) >= 1 << PAIR_BITS or max(batch.initial_index) >= LABEL_STRIDE:
            raise ValueError("an import past the bulk insert's limits")  # the importer's are lower
        cell_of, pairs = self.cell_of, self.pairs
        return [
            (s << SHAPE_SHIFT)
            | (pairs.setdefault(cell_of[s] * LABEL_STRIDE + i, len(pairs)) << INDEX_BITS)
            | i
            for s, i in zip(batch.shape, batch.initial_index)
        ]


def _drawn_codes(batch: ImportBatch, seed: int) -> list[str]:
    """Display codes of a small import (one piece): the file's, the others drawn."""
    given = batch.code
    drawer = CodeDrawer(random.Random(f"{seed}:import"), {c for c in given or () if c})
    if given is None:
        return [drawer.draw() for _ in range(len(batch))]
    return [c or drawer.draw() for c in given]


def _given_codes(batch: ImportBatch, seq0: int) -> list[str] | None:
    """Display codes of a big import (4-character codes would run out): the file's, the
    others I + hex(seq); None where the piece has none (the database writes those)."""
    if batch.code is None:
        return None
    return [c or f"I{seq:x}" for seq, c in enumerate(batch.code, seq0)]


class _Replacer:
    """A trial after an invalid one of the same cell, policy and initial condition is its
    replacement, across pieces: per trial, the seq it replaces (None: none); None for a
    piece where no trial replaces one."""

    def __init__(self) -> None:
        self.latest: dict[tuple, int] = {}  # the latest invalid trial per (cell, policy, initial)

    def replaces(self, batch: ImportBatch, seq0: int) -> list[int | None] | None:
        invalid = {i for i, sh in enumerate(batch.shapes) if sh.status == m.INVALID}
        if not self.latest and not invalid.intersection(batch.shape):
            return None
        out: list[int | None] = []
        for seq, (s, i) in enumerate(zip(batch.shape, batch.initial_index), seq0):
            sh = batch.shapes[s]
            key = (sh.task, sh.condition, sh.level, sh.policy, i)
            out.append(self.latest.pop(key, None))
            if s in invalid:
                self.latest[key] = seq
        return out if any(v is not None for v in out) else None


def sqlite_time(value: datetime | None) -> str | None:
    """A datetime as SQLAlchemy stores it in SQLite (microseconds always written), so the
    rows read back exactly as ORM-written ones do; PostgreSQL casts the same text."""
    if value is None:
        return None
    return "%04d-%02d-%02d %02d:%02d:%02d.%06d" % (  # noqa: UP031  one C call per value, per trial
        value.year,
        value.month,
        value.day,
        value.hour,
        value.minute,
        value.second,
        value.microsecond,
    )
