"""Checking a clean CSV import column by column, so a million rows cost a few seconds.

Row by row, a trial costs dozens of Python calls (the row path; this one is several times
cheaper, docs/performance.md). Here the file is read in chunks of rows, turned into columns, and each check runs over a
column in C (`zip`, `map`, `dict` look-ups): the shape columns are checked once per
distinct combination (`_CellIndex.shape`, shared with the row path), the initial condition
with one dictionary look-up per row, the rest only where the file has those columns.

This path takes only what it can check exactly as the row path would: a one-line-per-row
CSV file whose rows are all valid, each naming its initial condition. Anything else (a bad
row, a blank line, a quoted line break, a row without an initial, a time zone) returns None
and the caller reads the file again row by row, which handles or reports it with its line.
"""

from __future__ import annotations

import csv
import io
import itertools
import re
from collections.abc import Iterator
from datetime import datetime
from itertools import compress, repeat
from operator import add, mul
from typing import Any, Literal, cast

from evo0_eval.report.render.escape import CSV_TRIGGERS, csv_uncell
from evo0_eval.store.schema.models import INVALID
from evo0_eval.store.writes.imported import ImportBatch
from evo0_eval.transfer.records import MAX_ROWS, SHAPE_KEYS, RowError, Source

_TRIGGERED = re.compile("'[" + re.escape("".join(CSV_TRIGGERS)) + "]")
"""A ' before =, +, -, @, tab or CR: led by a literal, so `re` scans for the ' at memchr
speed (a pattern led by a class or ^ is a hundred times slower)."""
CHUNK = 65_536  # rows turned into columns at once: bounded memory, C-speed checks
CODE_MAX = 16
INDEX_STRIDE = 16_384  # > the most trials a task may have (10,000)


class Declined(Exception):
    """This path does not take the file: the row path must read it (see the module doc)."""


def check_columns(source: Source, index: Any) -> ImportBatch | None:
    """The file as one batch, or None where the row path must read it."""
    try:
        return ImportBatch.joined(list(column_chunks(source, index)))
    except Declined:
        return None


def column_chunks(source: Source, index: Any) -> Iterator[ImportBatch]:
    """The file's trials, checked, in pieces of CHUNK rows (`ImportBatch.joined` makes them
    one), so that the bulk insert can store a piece while the next is checked. Raises
    Declined at the first thing this path does not take, before or after some pieces.
    `index` is the importer's `_CellIndex`; its shapes become the pieces'. After the last
    piece `source` holds the file's row and line counts."""
    reader = csv.reader(io.StringIO(source.text, newline=""), strict=True)
    try:
        header = next(reader, None)
        if header is None or not "".join(header).strip():
            raise Declined
        names = source.check_header(header, 1)
        if "" in names or "initial" not in names:
            raise Declined
        checker = _Checker(names, index, source.text)
        records = 1
        for chunk in iter(lambda: list(itertools.islice(reader, CHUNK)), []):
            records += len(chunk)
            if records - 1 > MAX_ROWS or reader.line_num != records:
                raise Declined  # too many rows; a record over several lines
            piece = checker.add(chunk)
            if piece is None:
                raise Declined
            yield piece
    except csv.Error:
        raise Declined from None
    if records != source.lines or records == 1:
        raise Declined  # a blank line at the end; no rows
    source.header, source.rows = 1, records - 1


def export_quoted(text: str) -> bool:
    """Whether a value may start with the ' that export puts before a formula trigger
    (`csv_uncell`): such a ' at the start of a line or after a comma or a quote."""
    return any(m.start() == 0 or text[m.start() - 1] in ',"\n' for m in _TRIGGERED.finditer(text))


class _Checker:
    """The columns of the rows seen so far; `add` answers False at the first thing this
    path does not take."""

    def __init__(self, names: list[str], index: Any, text: str):
        self.names, self.index = names, index
        self.quoted = export_quoted(text)
        self.ids: dict[tuple, int] = {}  # raw shape values -> shape id
        self.labels = {
            (task, label): i
            for task, by_label in index.initials.items()
            for label, i in by_label.items()
        }
        self.used: set[int] = set()  # (cell and policy) * INDEX_STRIDE + initial, not invalid
        self.has_code = "code" in names
        self.times = [k for k in ("started_at", "ended_at") if k in names]
        self.cell_policy: dict[tuple, int] = {}
        self.shape_task: list[str] = []
        self.shape_used: list[int] = []  # per shape: its cell-and-policy number, -1: invalid

    def add(self, rows: list[list[str]]) -> ImportBatch | None:
        """The rows as a piece of the batch; None at the first thing this path does not
        take (a repeated initial condition included)."""
        width = len(self.names)
        if [] in rows or set(map(len, rows)) != {width}:
            return None
        columns = dict(zip(self.names, zip(*rows)))
        if self.quoted:
            columns = {k: tuple(map(csv_uncell, col)) for k, col in columns.items()}
        ids = self._shape_ids(columns, len(rows))
        if ids is None:
            return None
        given = list(map(str.strip, columns["initial"]))
        found = list(map(self.labels.get, zip(map(self.shape_task.__getitem__, ids), given)))
        if None in found:
            return None
        labels = cast("list[int]", found)  # every label was found
        if not self._unique(ids, labels):
            return None
        code = self._codes(columns) if self.has_code else None
        times = {key: self._times(columns[key]) for key in self.times}
        if code is False or False in times.values():
            return None
        return ImportBatch(
            tuple(self.index.shapes),
            ids,
            labels,
            code=code,  # no False left:
            started_at=times.get("started_at"),  # type: ignore[arg-type]  # not False
            ended_at=times.get("ended_at"),  # type: ignore[arg-type]  # not False
        )

    def _unique(self, ids: list[int], found: list[int]) -> bool:
        """Each initial condition used once per cell and policy (invalid trials aside), in
        this piece and the ones before it."""
        used = list(map(self.shape_used.__getitem__, ids))
        keys = list(map(add, map(mul, used, repeat(INDEX_STRIDE)), found))
        if -1 in used:
            keys = list(compress(keys, map((-1).__ne__, used)))
        before = len(self.used)
        self.used.update(keys)
        return len(self.used) - before == len(keys)

    def _shape_ids(self, columns: dict, n: int) -> list[int] | None:
        present = [k for k in SHAPE_KEYS if k in columns]
        raw = list(zip(*(columns[k] for k in present)))
        for key in dict.fromkeys(raw):
            if key not in self.ids:
                try:
                    sid, shape, _cell, used_key = self.index.shape(dict(zip(present, key)))
                except RowError:
                    return None
                self.ids[key] = sid
                self._describe(sid, shape, used_key)
        return list(map(self.ids.__getitem__, raw))

    def _describe(self, sid: int, shape, used_key: tuple) -> None:
        """Per shape id: its task (for the initial's label) and its cell-and-policy number
        (each initial condition is used once per cell and policy; invalid trials aside)."""
        while len(self.shape_task) <= sid:
            self.shape_task.append("")
            self.shape_used.append(-1)
        self.shape_task[sid] = shape.task
        if shape.status != INVALID:
            self.shape_used[sid] = self.cell_policy.setdefault(used_key, len(self.cell_policy))

    def _codes(self, columns: dict[str, Any]) -> list[str | None] | Literal[False]:
        codes = [c or None for c in map(str.strip, columns["code"])]
        if max(map(len, filter(None, codes)), default=0) > CODE_MAX:
            return False
        return codes

    def _times(self, column: tuple[str, ...]) -> list[datetime | None] | Literal[False]:
        values = list(map(str.strip, column))
        try:
            parsed = [datetime.fromisoformat(v) if v else None for v in values]
        except ValueError:
            return False
        if any(t is not None and t.tzinfo is not None for t in parsed):
            return False  # the row path converts time zones to UTC
        return parsed
