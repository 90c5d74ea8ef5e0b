"""`import`: trials recorded elsewhere (a spreadsheet, another lab) into a NEW campaign.

`records` reads the file (and rejects what it cannot read faithfully); every row is then
checked against the protocol (cell, policy, initial condition, score via
`scoring.validate_outcome`); any problem -> `FILE:LINE: message` for each bad row and nothing
is written. Valid files go in through one bulk transaction (`store.writes.bulk.insert_campaign`).
Columns are those `export` writes; only `task`, `policy` and the score are required. A row's
plain values are read by `transfer.row_values`, its outcome by `transfer.row_outcomes`; this
module finds its cell, shape and initial condition and gathers the batch.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from evo0_eval.protocol.schema import CellKey, Protocol
from evo0_eval.protocol.sim_tags import recordable_tags
from evo0_eval.scoring import Outcome
from evo0_eval.store.schema.models import DONE, INVALID, PENDING, SKIPPED
from evo0_eval.store.writes.imported import ImportBatch, TrialShape
from evo0_eval.transfer.records import MAX_SHOWN, SHAPE_KEYS, ImportErrors, RowError, Source
from evo0_eval.transfer.row_outcomes import row_metrics, row_outcome
from evo0_eval.transfer.row_values import BLANK, field_text, iso_time, optional, quoted

__all__ = [
    "ImportBatch",
    "ImportErrors",
    "check_file",
    "check_rows",
    "column_chunks",
    "validate_file",
]


class _CellIndex:
    """Cells, policies and initial conditions of a protocol, built once per import so that
    each row costs a few dict look-ups (rebuilding a task's labels per row made a 20k-row
    import quadratic)."""

    def __init__(self, protocol: Protocol):
        self.protocol = protocol
        self.labels = {t.id: t.initial_labels() for t in protocol.tasks}
        self.initials = {
            tid: {lab: i for i, lab in enumerate(labels)} for tid, labels in self.labels.items()
        }
        self.levels = {c.id: [lv.id for lv in c.effective_levels()] for c in protocol.conditions}
        self.policies = frozenset(protocol.policies.all)
        self.tags = recordable_tags(protocol)
        self._cells: dict[tuple, Any] = {}
        self._outcomes: dict[tuple, Any] = {}
        self.shapes: list[TrialShape] = []
        self._shapes: dict[tuple, Any] = {}

    def shape(self, row: dict) -> tuple[int, TrialShape, Any, tuple]:
        """(shape id, shape, cell, (cell key, policy)) of the row, memoised on its raw
        SHAPE_KEYS values (typed, so JSON's 1 and true stay apart): a million rows have a
        few dozen shapes, each checked once."""
        return _memo(self._shapes, _typed(row, SHAPE_KEYS), self._new_shape, row)

    def _new_shape(self, row: dict) -> tuple[int, TrialShape, Any, tuple]:
        shape, cell = _shape(row, self)
        self.shapes.append(shape)
        return len(self.shapes) - 1, shape, cell, (cell.key, shape.policy)

    def cell(self, row: dict) -> tuple[Any, CellKey]:
        """The row's cell and its key, from a memo of the raw (task, condition, level) values: a million
        rows name a few dozen cells. A RowError is remembered too (and raised afresh)."""
        return _memo(self._cells, _typed(row, ("task", "condition", "level")), self._find_cell, row)

    def outcome(self, row: dict, cell, cell_key: CellKey) -> Outcome | None:
        """The row's outcome (None: no score), memoised on the cell and the raw score, tag and
        note values, which repeat from row to row; Outcome is frozen, so rows share one."""
        key = (cell_key, *_typed(row, ("success", "score", "stages", "tags", "notes")))
        outcome = _memo(self._outcomes, key, lambda r: row_outcome(r, cell, self.tags), row)
        metrics = row_metrics(row) if outcome is not None else None
        if metrics:  # per trial, so kept out of the shared memo
            outcome = dataclasses.replace(outcome, extra={**outcome.extra, **metrics})
        return outcome

    def _find_cell(self, row: dict):
        task, cond, level = (
            field_text(row, "task"),
            field_text(row, "condition") or None,
            field_text(row, "level") or None,
        )
        if not task:
            raise RowError("task is missing")
        if cond is None and self.protocol.conditions:
            raise RowError(f"condition is missing (conditions: {', '.join(self.levels)})")
        if cond is not None and cond not in self.levels:
            raise RowError(
                f"unknown condition {quoted(cond)} (conditions: {', '.join(self.levels) or 'none'})"
            )
        if cond is not None and level is None and self.levels[cond] == [cond]:
            level = cond
        try:
            cell = self.protocol.cell(CellKey(task, cond, level))
            return cell, cell.key
        except KeyError:
            known = sorted({c.task.id for c in self.protocol.cells()})
            if task not in known:
                raise RowError(f"unknown task {quoted(task)} (tasks: {', '.join(known)})") from None
            shown = quoted(level)[1:-1] if level else level
            # .get(None) finds no levels (the condition left out)
            raise RowError(
                f"no cell {task}/{cond}/{shown} in the protocol (levels of {cond}: "
                f"{', '.join(self.levels.get(cond, []))})"  # type: ignore[arg-type]  # get(None)
            ) from None


MEMO_MAX = 10_000  # answers kept per memo: bounded however varied the file


def _typed(row: dict, keys: tuple[str, ...]) -> tuple:
    """The raw values with their types: JSON's true, 1 and 1.0 are equal dict keys but not
    the same value to validation."""
    values = tuple(map(row.get, keys))
    return values + tuple(map(type, values))


def _memo(memo: dict, key: tuple, compute, row: dict):
    try:
        hit = memo[key]
    except KeyError:
        try:
            hit = compute(row)
        except RowError as exc:
            hit = exc
        if len(memo) < MEMO_MAX:
            memo[key] = hit
    except TypeError:  # an unhashable value (a JSON list where text belongs): no memo
        return compute(row)
    if isinstance(hit, RowError):
        raise RowError(*hit.args)
    return hit


def _shape(row: dict, index: _CellIndex) -> tuple[TrialShape, Any]:
    """The row's shape and cell: everything about it but its initial condition, code and
    times. Pure in the SHAPE_KEYS values, so `_CellIndex.shape` memoises it."""
    cell, cell_key = index.cell(row)
    policy = field_text(row, "policy")
    if policy not in index.policies:
        raise RowError(
            f"unknown policy {quoted(policy)} (policies: {', '.join(index.protocol.policies.all)})"
        )
    status = field_text(row, "status").lower() or DONE
    if status not in (DONE, PENDING, INVALID, SKIPPED):
        raise RowError(f"status must be done, pending, invalid or skipped, not {quoted(status)}")
    outcome = index.outcome(row, cell, cell_key)
    if status == DONE and outcome is None:
        raise RowError("no score (success, score or stages) for a done trial")
    if status in (PENDING, SKIPPED) and outcome is not None:
        raise RowError(f"a {status} trial has no score")
    operator = field_text(row, "operator") or "import"
    if len(operator) > 64:
        raise RowError("operator is longer than 64 characters")
    station = optional(row, "station") if outcome is not None else None
    if station and len(station) > 64:
        raise RowError("station is longer than 64 characters")
    reason = optional(row, "invalid_reason") or (
        "imported as invalid" if status == INVALID else None
    )
    shape = TrialShape(
        cell_key.task,
        cell_key.condition,
        cell_key.level,
        policy,
        status,
        outcome,
        operator,
        station,
        optional(row, "binding"),
        optional(row, "artifact"),
        reason if status == INVALID else None,
        tuple(cell.score.stage_names()),
    )
    return shape, cell


class _Columns:
    """The batch being filled row by row (the reading path for files the column path
    does not take)."""

    def __init__(self):
        self.shape, self.initial_index = [], []
        self.code, self.started_at, self.ended_at = [], [], []
        self.initials_recorded = True

    def add(self, line: int, row: dict, index: _CellIndex, used: dict) -> None:
        shape_id, shape, cell, used_key = index.shape(row)
        given = field_text(row, "initial")
        i, _ = _initial(given, cell, used_key, shape.status, index, used, line)
        code = optional(row, "code")
        if code and len(code) > 16:
            raise RowError("code is longer than 16 characters")
        started = iso_time(row, "started_at") if row.get("started_at") not in BLANK else None
        ended = iso_time(row, "ended_at") if row.get("ended_at") not in BLANK else None
        self.shape.append(shape_id)
        self.initial_index.append(i)
        self.code.append(code)
        self.started_at.append(started)
        self.ended_at.append(ended)
        self.initials_recorded &= bool(given)

    def batch(self, shapes: list[TrialShape]) -> ImportBatch:
        return ImportBatch(
            shapes,
            self.shape,
            self.initial_index,
            self.code,
            self.started_at,
            self.ended_at,
            self.initials_recorded,
        )


def _initial(
    given: str, cell, key: tuple, status: str, index: _CellIndex, used: dict, line: int
) -> tuple[int, str]:
    """(index, label) of the row's initial condition: the one it names, else the next
    unused one of its cell and policy; each is used once per cell and policy, invalid
    trials aside (their replacement runs the same one)."""
    policy, labels = key[1], index.initials[cell.task.id]
    if given:
        if given not in labels:
            raise RowError(f"unknown initial condition {quoted(given)} for task {cell.task.id!r}")
        i, initial = labels[given], given
    else:
        i = len(used.get(key, ()))
        if i >= cell.task.trials:
            raise RowError(f"more than {cell.task.trials} trials for {policy} in this cell")
        initial = index.labels[cell.task.id][i]
    if status != INVALID:
        seen = used.setdefault(key, {})
        if i in seen:
            raise RowError(
                f"initial condition {quoted(initial)} of {policy} already on line {seen[i]}"
            )
        seen[i] = line
    return i, initial


def check_file(path: Path, protocol: Protocol) -> tuple[ImportBatch, Source]:
    """All rows as one batch and the file they came from (for its row and line counts), or
    ImportErrors naming every bad line. A clean CSV file is checked column by column
    (`transfer.columns`); anything that path does not take, a bad row included, is read
    again row by row, which reports it."""
    from evo0_eval.transfer.columns import check_columns

    source = Source(path)
    batch = check_columns(source, _CellIndex(protocol)) if source.kind == "csv" else None
    if batch is not None:
        return batch, source
    again = Source(path, text=source.text)
    return check_rows(again, protocol), again


def column_chunks(source: Source, protocol: Protocol) -> Iterator[ImportBatch]:
    """The column path's pieces (`transfer.columns.column_chunks`), which raises Declined
    where the row path must read the file."""
    from evo0_eval.transfer.columns import column_chunks as chunks

    return chunks(source, _CellIndex(protocol))


def check_rows(source: Source, protocol: Protocol) -> ImportBatch:
    """The row path: every row checked on its own, or ImportErrors naming every bad line
    (the first MAX_SHOWN kept, the rest counted, so a file of bad rows costs no memory
    per row). `source` is read from the start and holds the counts after."""
    index, columns, more = _CellIndex(protocol), _Columns(), 0
    used: dict[Any, Any] = {}
    errors: list[str] = []
    for line, row in source.records():
        try:
            if isinstance(row, RowError):
                raise row
            columns.add(line, row, index, used)
        except RowError as exc:
            if len(errors) < MAX_SHOWN:
                errors.append(f"{source.path}:{line}: {exc}")
            else:
                more += 1
    if errors:
        raise ImportErrors(errors, more)
    if not columns.shape:
        raise ImportErrors([f"{source.path}:1: no trials in the file"])
    return columns.batch(index.shapes)


def validate_file(path: Path, protocol: Protocol) -> ImportBatch:
    """All rows as one batch, or ImportErrors naming every bad line."""
    return check_file(path, protocol)[0]
