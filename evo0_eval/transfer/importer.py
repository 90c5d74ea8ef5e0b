"""`import`: trials recorded elsewhere (a spreadsheet, another lab) into a NEW campaign.

`records` reads the file (and rejects what it cannot read faithfully); every row is then
checked against the protocol (cell, policy, initial condition, score via
`scoring.validate_outcome`); any problem -> `FILE:LINE: message` for each bad row and nothing
is written. Valid files go in through one bulk transaction (`store.bulk.insert_campaign`).
Columns are those `export` writes; only `task`, `policy` and the score are required.
"""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from evo0_eval.protocol.schema import CellKey, Protocol
from evo0_eval.scores import RowScore
from evo0_eval.scoring import NO, YES, Outcome, ScoreError, validate_outcome
from evo0_eval.store.bulk import ImportedTrial
from evo0_eval.store.models import DONE, INVALID, PENDING
from evo0_eval.transfer.records import MAX_SHOWN, ImportErrors, RowError, Source

__all__ = ["ImportErrors", "ImportedTrial", "check_file", "validate_file"]


SHOWN_CHARS = 40  # of a bad value echoed in an error: a 30 MB cell is not printed back


def _q(value: Any) -> str:
    """A bad value as an error message quotes it: repr, at most SHOWN_CHARS characters."""
    text = repr(value)
    return text if len(text) <= SHOWN_CHARS else text[:SHOWN_CHARS - 1] + "…"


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
    raise RowError(f"{what} must be y or n, not {_q(v)}")


def _time(row: dict, key: str) -> datetime | None:
    t = _text(row, key)
    if not t:
        return None
    try:
        value = datetime.fromisoformat(t)
        return value.astimezone(UTC).replace(tzinfo=None) if value.tzinfo else value
    except ValueError:
        raise RowError(f"{key} is not an ISO date-time: {_q(t)}") from None
    except OverflowError:  # a time zone that moves year 1 or 9999 out of range
        raise RowError(f"{key} is out of range in UTC: {_q(t)}") from None


class _CellIndex:
    """Cells, policies and initial conditions of a protocol, built once per import so that
    each row costs a few dict look-ups (rebuilding a task's labels per row made a 20k-row
    import quadratic)."""

    def __init__(self, protocol: Protocol):
        self.protocol = protocol
        self.labels = {t.id: t.initial_labels() for t in protocol.tasks}
        self.initials = {tid: {lab: i for i, lab in enumerate(labels)}
                         for tid, labels in self.labels.items()}
        self.levels = {c.id: [lv.id for lv in c.effective_levels()] for c in protocol.conditions}
        self.policies = frozenset(protocol.policies.all)

    def cell(self, row: dict):
        task, cond, level = _text(row, "task"), _text(row, "condition") or None, _text(row, "level") or None
        if not task:
            raise RowError("task is missing")
        if cond is None and self.protocol.conditions:
            raise RowError(f"condition is missing (conditions: {', '.join(self.levels)})")
        if cond is not None and cond not in self.levels:
            raise RowError(f"unknown condition {_q(cond)} (conditions: {', '.join(self.levels) or 'none'})")
        if cond is not None and level is None and self.levels[cond] == [cond]:
            level = cond
        try:
            return self.protocol.cell(CellKey(task, cond, level))
        except KeyError:
            known = sorted({c.task.id for c in self.protocol.cells()})
            if task not in known:
                raise RowError(f"unknown task {_q(task)} (tasks: {', '.join(known)})")
            shown = _q(level)[1:-1] if level else level
            raise RowError(f"no cell {task}/{cond}/{shown} in the protocol (levels of {cond}: "
                           f"{', '.join(self.levels.get(cond, []))})") from None


def _outcome(row: dict, cell, tags_allowed: list[str]) -> Outcome | None:
    spec = cell.score
    success, score, stages = _text(row, "success"), _text(row, "score"), row.get("stages")
    if not success and not score and stages in (None, "", {}):
        return None
    tags = row.get("tags") or []
    tags = tuple(tags) if isinstance(tags, list) else tuple(
        t.strip() for t in str(tags).split(",") if t.strip())
    try:
        fields = spec.from_row(RowScore(success, score, stages, _bool, _stages))
    except ScoreError as exc:
        raise RowError(str(exc)) from None
    kw: dict[str, Any] = dict(tags=tags, notes=_text(row, "notes"), **fields)
    unknown = [t for t in tags if t not in tags_allowed]
    if unknown:
        raise RowError(f"unknown failure tag {_q(unknown[0])}")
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
            raise RowError(f"stage {_q(name)} where {want!r} was expected (stages: {', '.join(names)})")
    return tuple(_bool(v, f"stage {n}") for (_, v), n in zip(items, names))


def _trial(line: int, row: dict, index: _CellIndex, used: dict) -> ImportedTrial:
    cell = index.cell(row)
    policy = _text(row, "policy")
    if policy not in index.policies:
        raise RowError(f"unknown policy {_q(policy)} (policies: {', '.join(index.protocol.policies.all)})")
    status = _text(row, "status").lower() or DONE
    if status not in (DONE, PENDING, INVALID):
        raise RowError(f"status must be done, pending or invalid, not {_q(status)}")
    outcome = _outcome(row, cell, index.protocol.failure_tags)
    if status == DONE and outcome is None:
        raise RowError("no score (success, score or stages) for a done trial")
    if status == PENDING and outcome is not None:
        raise RowError("a pending trial has no score")
    key = (cell.key, policy)
    initial, labels = _text(row, "initial"), index.initials[cell.task.id]
    if initial:
        if initial not in labels:
            raise RowError(f"unknown initial condition {_q(initial)} for task {cell.task.id!r}")
        i = labels[initial]
    else:
        i = len(used.get(key, ()))
        if i >= cell.task.trials:
            raise RowError(f"more than {cell.task.trials} trials for {policy} in this cell")
        initial = index.labels[cell.task.id][i]
    if status != INVALID:
        seen = used.setdefault(key, {})
        if i in seen:
            raise RowError(f"initial condition {_q(initial)} of {policy} already on line {seen[i]}")
        seen[i] = line
    code, operator = _text(row, "code") or None, _text(row, "operator") or "import"
    if code and len(code) > 16:
        raise RowError("code is longer than 16 characters")
    if len(operator) > 64:
        raise RowError("operator is longer than 64 characters")
    started, ended = _time(row, "started_at"), _time(row, "ended_at")
    return ImportedTrial(
        line=line, task=cell.task.id, condition=cell.key.condition, level=cell.key.level, initial=initial,
        initial_index=i, policy=policy, code=code, status=status, outcome=outcome,
        operator=operator, started_at=started, ended_at=ended,
        binding=_text(row, "binding") or None, artifact=_text(row, "artifact") or None,
        invalid_reason=_text(row, "invalid_reason") or ("imported as invalid" if status == INVALID else None),
        initial_given=bool(_text(row, "initial")))


def check_file(path: Path, protocol: Protocol) -> tuple[list[ImportedTrial], Source]:
    """All rows as trials and the file they came from (for its row and line counts), or
    ImportErrors naming every bad line (the first MAX_SHOWN kept, the rest counted, so a
    file of bad rows costs no memory per row)."""
    source = Source(path)
    index, used = _CellIndex(protocol), {}
    trials, errors, more = [], [], 0
    for line, row in source.records():
        try:
            if isinstance(row, RowError):
                raise row
            trials.append(_trial(line, row, index, used))
        except RowError as exc:
            if len(errors) < MAX_SHOWN:
                errors.append(f"{path}:{line}: {exc}")
            else:
                more += 1
    if errors:
        raise ImportErrors(errors, more)
    if not trials:
        raise ImportErrors([f"{path}:1: no trials in the file"])
    return trials, source


def validate_file(path: Path, protocol: Protocol) -> list[ImportedTrial]:
    """All rows as trials, or ImportErrors naming every bad line."""
    return check_file(path, protocol)[0]
