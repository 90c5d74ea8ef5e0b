"""One import row's outcome: its score fields read by the cell's score kind (success, ring
score or stage results), its failure tags and notes, checked by `scoring.validate_outcome`,
and its execution metrics (the export's duration columns), so export → import keeps them.
"""

from __future__ import annotations

import math
from typing import Any

from evo0_eval.scores import RowScore
from evo0_eval.scoring import Outcome, ScoreError, validate_outcome
from evo0_eval.store.reads.execution import METRIC_COLUMNS
from evo0_eval.transfer.records import RowError
from evo0_eval.transfer.row_values import field_text, quoted, yes_no


def row_outcome(row: dict, cell, tags_allowed: list[str]) -> Outcome | None:
    spec = cell.score
    success, score, stages = field_text(row, "success"), field_text(row, "score"), row.get("stages")
    if not success and not score and stages in (None, "", {}):
        return None
    tags = row.get("tags") or []
    tags = (
        tuple(tags)
        if isinstance(tags, list)
        else tuple(t.strip() for t in str(tags).split(",") if t.strip())
    )
    try:
        fields = spec.from_row(RowScore(success, score, stages, yes_no, stage_results))
    except ScoreError as exc:
        raise RowError(str(exc)) from None
    kw: dict[str, Any] = dict(tags=tags, notes=field_text(row, "notes"), **fields)
    unknown = [t for t in tags if t not in tags_allowed]
    if unknown:
        raise RowError(f"unknown failure tag {quoted(unknown[0])}")
    outcome = Outcome(**kw)
    try:
        validate_outcome(spec, outcome, tags_allowed)
    except ScoreError as exc:
        raise RowError(str(exc)) from None
    return outcome


COUNTS = frozenset({"policy_calls", "clamps"})


def row_metrics(row: dict) -> dict[str, float | int]:
    """The export's execution metrics (store.reads.execution) as the outcome's `extra`, where
    store.reads.execution reads them back, so export → import keeps the duration table."""
    out: dict[str, float | int] = {}
    for key in METRIC_COLUMNS:
        value = row.get(key)
        if value is None or (isinstance(value, str) and not value.strip()):
            continue
        try:
            number = float(value) if not isinstance(value, bool) else math.nan
        except ValueError:
            raise RowError(f"{key} must be a number, not {quoted(value)}") from None
        if not math.isfinite(number) or number < 0:
            raise RowError(f"{key} must be a number ≥ 0, not {quoted(value)}")
        if key in COUNTS and number != int(number):
            raise RowError(f"{key} must be a whole number, not {quoted(value)}")
        out[key] = int(number) if key in COUNTS else number
    return out


def stage_results(value: Any, names: list[str]) -> tuple[bool, ...]:
    """{name: bool}, [bool, ...] or 'name=y,name=n' text, in the protocol's stage order."""
    if isinstance(value, dict):
        items = list(value.items())
    elif isinstance(value, list):
        items = [(None, v) for v in value]
    else:
        items = [
            (p.partition("=")[0].strip() if "=" in p else None, p.rpartition("=")[2])
            for p in str(value or "").replace(";", ",").split(",")
            if p.strip()
        ]
    if len(items) != len(names):
        raise RowError(f"expected {len(names)} stage results ({', '.join(names)})")
    for (name, _), want in zip(items, names):
        if name is not None and name != want:
            raise RowError(
                f"stage {quoted(name)} where {want!r} was expected (stages: {', '.join(names)})"
            )
    return tuple(yes_no(v, f"stage {n}") for (_, v), n in zip(items, names))
