"""What the console shows and accepts, as plain data: a trial's view (exactly what the CLI
shows before scoring, never the policy while blinded), a stored outcome as JSON, and the
score parsers for the API body and the page's form. Pure apart from the reads it is given."""

from __future__ import annotations

import math
from typing import Any

from evo0_eval.backends.cell_text import instruction_note, setup_text
from evo0_eval.protocol.schema import Cell, Protocol
from evo0_eval.scoring import Outcome, ScoreError, ScoreSpec, describe_score, parse_tags
from evo0_eval.service.outcomes import stored_outcome
from evo0_eval.service.views import Stored, TrialView
from evo0_eval.store.schema import models as m
from evo0_eval.textsafe import NUL_REFUSAL, has_nul

NOTES_MAX = 4000
KEY_MAX = 128


def cell_of(protocol: Protocol, trial: m.Trial | TrialView) -> Cell:
    for cell in protocol.cells():
        if cell.key == (trial.task, trial.condition, trial.level):
            return cell
    raise ScoreError(f"trial {trial.id} names a cell the protocol does not have")


def score_spec(spec: ScoreSpec) -> dict:
    """{kind, ...what its inputs need}: how to score, for a script or the page."""
    return spec.web_spec()


def trial_view(protocol: Protocol, trial: m.Trial | TrialView) -> dict:
    """The fields of GET /api/v1/next; the page adds progress and (unblinded) the policy."""
    cell = cell_of(protocol, trial)
    return {
        "trial": trial.id,
        "seq": trial.seq,
        "code": trial.code,
        "task": trial.task,
        "condition": trial.condition,
        "level": trial.level,
        "initial": trial.initial,
        "task_title": cell.task.title,
        "condition_title": cell.condition.title if cell.condition is not None else None,
        # a cell has a level exactly when it has a condition
        "level_title": (
            cell.level.title  # type: ignore[union-attr]  # a level when a condition
            if cell.condition is not None and cell.level.id != cell.condition.id  # type: ignore[union-attr]  # same
            else None
        ),
        "instruction": cell.instruction,
        "instruction_note": instruction_note(cell),
        "setup": setup_text(cell, trial.initial),
        "score": score_spec(cell.score),
        "failure_tags": list(protocol.failure_tags),
        "video": trial.artifact if isinstance(trial, TrialView) else None,
    }


def api_score(spec: ScoreSpec, outcome: Outcome | m.Outcome) -> Any:
    """The API's form of a score, as the kind defines it (a bool, an int, a list of bools)."""
    if isinstance(outcome, m.Outcome):
        outcome = stored_outcome(outcome, spec)
    return spec.api_value(outcome)


def stored_json(protocol: Protocol, stored: Stored) -> dict:
    """A stored outcome (service.Stored) as the API returns it (and the page's "saved" echo
    shows it)."""
    spec = cell_of(protocol, stored.trial).score
    out = stored.outcome
    return {
        "trial": stored.trial.id,
        "code": stored.trial.code,
        "version": stored.version,
        "kind": spec.kind,
        "score": api_score(spec, out),
        "summary": describe_score(spec, out),
        "tags": list(out.tags),
        "notes": out.notes,
        "duration_s": out.extra.get("duration_s"),
        "key": out.extra.get("key"),
        "operator": stored.operator,
        "recorded_at": stored.recorded_at.isoformat() + "Z",
    }


def parse_api_score(spec: ScoreSpec, score: Any) -> Outcome:
    """A JSON score for `spec`; a ScoreError (one line) for anything else."""
    return spec.parse_api(score)


def parse_tag_list(allowed: list[str], tags: list[str]) -> tuple[str, ...]:
    bad = [t for t in tags if not isinstance(t, str) or "," in t]
    if bad:
        raise ScoreError(f"unknown failure tag {bad[0]!r}; known: {', '.join(allowed)}")
    return parse_tags(allowed, ",".join(tags))


def parse_notes(notes: str) -> str:
    if len(notes) > NOTES_MAX:
        raise ScoreError(f"notes are {len(notes)} characters; at most {NOTES_MAX}")
    if has_nul(notes):
        raise ScoreError(f"notes: the text {NUL_REFUSAL}")
    return notes.strip()


def parse_reason(reason: str) -> str:
    """An invalidation's reason: said, and storable (one line, the same on every store)."""
    reason = reason.strip()
    if not reason:
        raise ScoreError("say why the trial is invalid (e.g. gripper fault)")
    if has_nul(reason):
        raise ScoreError(f"reason: the text {NUL_REFUSAL}")
    return reason[:500]


def parse_stop_reason(reason: str) -> str:
    """Why the robot was stopped: the button's own words when none is typed."""
    reason = reason.strip() or "Stop robot pressed in the console"
    if has_nul(reason):
        raise ScoreError(f"reason: the text {NUL_REFUSAL}")
    return reason[:500]


def parse_duration(value: Any) -> float | None:
    if value is None or value == "":
        return None
    try:
        d = float(value)
    except (TypeError, ValueError):
        raise ScoreError(
            f"duration_s must be a number of seconds, not {str(value)[:20]!r}"
        ) from None
    if not math.isfinite(d) or not 0 <= d <= 86400:
        raise ScoreError(f"duration_s must be 0..86400 seconds, not {value}")
    return round(d, 3)


def parse_form_score(spec: ScoreSpec, form) -> Outcome:
    """The page's score inputs (the kind's partial under templates/score/) as an Outcome."""
    return spec.parse_form(form)


def prefill(spec: ScoreSpec, outcome: Outcome | None) -> dict:
    """Form values from a previous (undone) outcome: what the page pre-selects."""
    if outcome is None:
        return {"tags": [], "notes": ""}
    return {"tags": list(outcome.tags), "notes": outcome.notes, **spec.prefill(outcome)}
