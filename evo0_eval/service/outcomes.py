"""Outcomes as the operator sees them: whether a trial was a full success (so failure tags
are asked), a stored outcome row as the value it was recorded from, and the one-line echo
used after `Saved.`, on resume, by `undo` and by `amend`'s before -> after."""

from __future__ import annotations

from evo0_eval.protocol.schema import Cell
from evo0_eval.scoring import Outcome, ScoreSpec, describe_score
from evo0_eval.store.schema import models as m

__all__ = ["asks_tags", "clip", "describe_outcome", "full_success", "stored_outcome"]


def clip(text: str, limit: int = 80) -> str:
    """At most `limit` characters of `text`, for echoing what someone typed."""
    return text if len(text) <= limit else f"{text[:limit]}... ({len(text)} characters)"


def full_success(spec: ScoreSpec, outcome: Outcome) -> bool:
    """A top ring, a y, or every stage passed: no failure tags to ask for."""
    return spec.full_marks(outcome)


def asks_tags(protocol, spec: ScoreSpec, outcome: Outcome) -> bool:
    """Whether failure tags belong with this score: only after a trial that was not a full
    success, unless the protocol says `ask_tags: always`. The terminal asks by it and the
    service refuses tags by it, so every face stores the same kind of answer."""
    return getattr(protocol, "ask_tags", "on_failure") == "always" or not full_success(
        spec, outcome
    )


def stored_outcome(row: m.Outcome, spec: ScoreSpec | None = None) -> Outcome:
    """A stored outcome version as the scoring value it was recorded from; its stage rows are
    read only when the kind has stages (or, with no spec, whenever there are any)."""
    wanted = spec is None or spec.needs_stage_rows
    stages = tuple(st.passed for st in row.stages) if wanted and row.stages else None
    return Outcome(
        success=row.success,
        score=row.score,
        stages=stages,
        tags=tuple(row.tags or ()),
        notes=row.notes or "",
        extra=dict(row.extra or {}),
    )


def describe_outcome(cell: Cell, outcome: Outcome) -> str:
    """One line of what is stored: 'ring 4/5, tags no_grasp, notes ...'."""
    kind = "ring " if cell.score.ordinal else ""
    tags = ",".join(outcome.tags) or "none"
    notes = f", notes {clip(outcome.notes, 60)!r}" if outcome.notes else ""
    return f"{kind}{describe_score(cell.score, outcome)}, tags {tags}{notes}"
