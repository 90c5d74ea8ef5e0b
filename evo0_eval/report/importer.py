"""`import`: trials recorded elsewhere (a spreadsheet, another lab) into a NEW campaign.

Every row is checked against the protocol first (cell, policy, initial condition, score via
`scoring.validate_outcome`); any problem -> `FILE:LINE: message` for each bad row and nothing
is written. Valid files go in through one bulk transaction (`bulk.insert_campaign`).
Columns are those `export` writes; only `task`, `policy` and the score are required.
"""

from __future__ import annotations

import csv
import json
from collections.abc import Iterator
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from evo0_eval.errors import UserError
from evo0_eval.protocol.schema import BinaryScore, Protocol, RingsScore
from evo0_eval.report.escape import csv_uncell
from evo0_eval.scoring import NO, YES, Outcome, ScoreError, validate_outcome
from evo0_eval.store.models import DONE, INVALID, PENDING

MAX_SHOWN = 20


class ImportErrors(UserError):
    """Every bad row, each as FILE:LINE: message."""

    def __init__(self, lines: list[str]):
        shown = lines[:MAX_SHOWN] + ([f"... and {len(lines) - MAX_SHOWN} more"]
                                     if len(lines) > MAX_SHOWN else [])
        super().__init__("\n".join(shown) + "\nnothing was imported")
        self.lines = lines


class RowError(ValueError):
    pass


@dataclass(frozen=True)
class ImportedTrial:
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


def read_records(path: Path) -> Iterator[tuple[int, dict[str, Any]]]:
    """(line number, row) from a .csv or .jsonl/.ndjson file."""
    suffix = path.suffix.lower()
    try:
        f = path.open(encoding="utf-8-sig", newline="")  # spreadsheets often write a BOM
    except OSError as exc:
        raise UserError(f"cannot read: {exc.strerror}", location=str(path)) from None
    with f:
        if suffix == ".csv":
            reader = csv.DictReader(f)
            start = 2
            for row in reader:
                if None in row:
                    raise ImportErrors([f"{path}:{start}: more values than header columns"])
                yield start, {k.strip(): csv_uncell(v) for k, v in row.items() if k}
                start = reader.line_num + 1
        elif suffix in (".jsonl", ".ndjson"):
            for no, text in enumerate(f, start=1):
                if text.strip():
                    yield no, _json_row(path, no, text)
        else:
            raise UserError("import reads .csv or .jsonl files", location=str(path))


def _json_row(path: Path, no: int, text: str) -> dict[str, Any]:
    try:
        row = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ImportErrors([f"{path}:{no}: not JSON: {exc.msg}"]) from None
    if not isinstance(row, dict):
        raise ImportErrors([f"{path}:{no}: each line must be a JSON object"])
    return row


def _text(row: dict, key: str) -> str:
    v = row.get(key)
    return "" if v is None else str(v).strip()


def _bool(v: Any, what: str) -> bool:
    if isinstance(v, bool):
        return v
    t = str(v).strip().lower()
    if t in YES:
        return True
    if t in NO:
        return False
    raise RowError(f"{what} must be y or n, not {v!r}")


def _time(row: dict, key: str) -> datetime | None:
    t = _text(row, key)
    if not t:
        return None
    try:
        value = datetime.fromisoformat(t)
    except ValueError:
        raise RowError(f"{key} is not an ISO date-time: {t!r}") from None
    return value.astimezone(UTC).replace(tzinfo=None) if value.tzinfo else value


class _CellIndex:
    """Cells, policies and initial conditions of a protocol, looked up per row."""

    def __init__(self, protocol: Protocol):
        self.protocol = protocol
        self.cells = {c.key: c for c in protocol.cells()}
        self.initials = {t.id: {lab: i for i, lab in enumerate(t.initial_labels())}
                         for t in protocol.tasks}
        self.levels = {c.id: [lv.id for lv in c.effective_levels()] for c in protocol.conditions}

    def cell(self, row: dict):
        task, cond, level = _text(row, "task"), _text(row, "condition") or None, _text(row, "level") or None
        if not task:
            raise RowError("task is missing")
        if cond is None and self.protocol.conditions:
            raise RowError(f"condition is missing (conditions: {', '.join(self.levels)})")
        if cond is not None and cond not in self.levels:
            raise RowError(f"unknown condition {cond!r} (conditions: {', '.join(self.levels) or 'none'})")
        if cond is not None and level is None and self.levels[cond] == [cond]:
            level = cond
        cell = self.cells.get((task, cond, level))
        if cell is None:
            known = sorted({k[0] for k in self.cells})
            if task not in known:
                raise RowError(f"unknown task {task!r} (tasks: {', '.join(known)})")
            raise RowError(f"no cell {task}/{cond}/{level} in the protocol (levels of {cond}: "
                           f"{', '.join(self.levels.get(cond, []))})")
        return cell


def _outcome(row: dict, cell, tags_allowed: list[str]) -> Outcome | None:
    spec = cell.score
    success, score, stages = _text(row, "success"), _text(row, "score"), row.get("stages")
    if not success and not score and stages in (None, "", {}):
        return None
    tags = row.get("tags") or []
    tags = tuple(tags) if isinstance(tags, list) else tuple(
        t.strip() for t in str(tags).split(",") if t.strip())
    kw: dict[str, Any] = dict(tags=tags, notes=_text(row, "notes"))
    if isinstance(spec, RingsScore):
        try:
            kw["score"] = int(score)
        except ValueError:
            raise RowError(f"ring score must be an integer 0..{spec.max}, not {score!r}") from None
        if success:
            raise RowError("a ring score has no success column")
    elif isinstance(spec, BinaryScore):
        if score or stages not in (None, "", {}):
            raise RowError("a binary score takes only success (y/n)")
        kw["success"] = _bool(success, "success")
    else:
        kw["stages"] = _stages(stages, spec.stages)
        kw["success"] = _bool(success, "success") if success else kw["stages"][-1]
    outcome = Outcome(**kw)
    try:
        validate_outcome(spec, outcome, tags_allowed)
    except ScoreError as exc:
        raise RowError(str(exc)) from None
    return outcome


def _stages(value: Any, names: list[str]) -> tuple[bool, ...]:
    """{name: bool}, [bool, ...] or 'name=y,name=n' text, in the protocol's stage order."""
    if isinstance(value, dict):
        items = list(value.items())
    elif isinstance(value, list):
        items = [(None, v) for v in value]
    else:
        items = [(p.partition("=")[0].strip() if "=" in p else None, p.rpartition("=")[2])
                 for p in str(value or "").replace(";", ",").split(",") if p.strip()]
    if len(items) != len(names):
        raise RowError(f"expected {len(names)} stage results ({', '.join(names)})")
    for (name, _), want in zip(items, names):
        if name is not None and name != want:
            raise RowError(f"stage {name!r} where {want!r} was expected (stages: {', '.join(names)})")
    return tuple(_bool(v, f"stage {n}") for (_, v), n in zip(items, names))


def _trial(line: int, row: dict, index: _CellIndex, used: dict) -> ImportedTrial:
    cell = index.cell(row)
    policy = _text(row, "policy")
    if policy not in index.protocol.policies.all:
        raise RowError(f"unknown policy {policy!r} (policies: {', '.join(index.protocol.policies.all)})")
    status = _text(row, "status").lower() or DONE
    if status not in (DONE, PENDING, INVALID):
        raise RowError(f"status must be done, pending or invalid, not {status!r}")
    outcome = _outcome(row, cell, index.protocol.failure_tags)
    if status == DONE and outcome is None:
        raise RowError("no score (success, score or stages) for a done trial")
    if status == PENDING and outcome is not None:
        raise RowError("a pending trial has no score")
    key = (cell.key, policy)
    initial, labels = _text(row, "initial"), index.initials[cell.task.id]
    if initial:
        if initial not in labels:
            raise RowError(f"unknown initial condition {initial!r} for task {cell.task.id!r}")
        i = labels[initial]
    else:
        i = len(used.get(key, ()))
        if i >= cell.task.trials:
            raise RowError(f"more than {cell.task.trials} trials for {policy} in this cell")
        initial = cell.task.initial_labels()[i]
    if status != INVALID:
        seen = used.setdefault(key, {})
        if i in seen:
            raise RowError(f"initial condition {initial!r} of {policy} already on line {seen[i]}")
        seen[i] = line
    code = _text(row, "code") or None
    if code and len(code) > 16:
        raise RowError("code is longer than 16 characters")
    started, ended = _time(row, "started_at"), _time(row, "ended_at")
    return ImportedTrial(
        line=line, task=cell.task.id, condition=cell.key[1], level=cell.key[2], initial=initial,
        initial_index=i, policy=policy, code=code, status=status, outcome=outcome,
        operator=_text(row, "operator") or "import", started_at=started, ended_at=ended,
        binding=_text(row, "binding") or None, artifact=_text(row, "artifact") or None,
        invalid_reason=_text(row, "invalid_reason") or ("imported as invalid" if status == INVALID else None))


def validate_file(path: Path, protocol: Protocol) -> list[ImportedTrial]:
    """All rows as trials, or ImportErrors naming every bad line."""
    index, used = _CellIndex(protocol), {}
    trials, errors = [], []
    for line, row in read_records(path):
        try:
            trials.append(_trial(line, row, index, used))
        except RowError as exc:
            errors.append(f"{path}:{line}: {exc}")
    if errors:
        raise ImportErrors(errors)
    if not trials:
        raise ImportErrors([f"{path}:1: no trials in the file"])
    return trials
