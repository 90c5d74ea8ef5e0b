"""What the console shows and accepts, as plain data: a trial's view (exactly what the CLI
shows before scoring, never the policy while blinded), a stored outcome as JSON, and the
score parsers for the API body and the page's form. Pure apart from the reads it is given."""

from __future__ import annotations

import math
from typing import Any

from evo0_eval.backends.operator import setup_text
from evo0_eval.protocol.schema import Cell, Protocol
from evo0_eval.scoring import (
    Outcome, ScoreError, ScoreSpec, describe_score, outcome_from_stages, parse_ring, parse_tags,
    parse_yes_no,
)
from evo0_eval.store import models as m

NOTES_MAX = 4000
KEY_MAX = 128


def cell_of(protocol: Protocol, trial: m.Trial) -> Cell:
    for cell in protocol.cells():
        if cell.key == (trial.task, trial.condition, trial.level):
            return cell
    raise ScoreError(f"trial {trial.id} names a cell the protocol does not have")


def score_spec(spec: ScoreSpec) -> dict:
    """{kind, max?, labels?, stages?}: how to score, for a script or the page."""
    out: dict[str, Any] = {"kind": spec.kind}
    if spec.kind == "rings":
        out["max"] = spec.max
        out["labels"] = {str(k): v for k, v in sorted(spec.labels.items())}
    if spec.kind == "stages":
        out["stages"] = list(spec.stages)
    return out


def trial_view(protocol: Protocol, trial: m.Trial) -> dict:
    """The fields of GET /api/v1/next; the page adds progress and (unblinded) the policy."""
    cell = cell_of(protocol, trial)
    return {
        "trial": trial.id, "seq": trial.seq, "code": trial.code, "task": trial.task,
        "condition": trial.condition, "level": trial.level, "initial": trial.initial,
        "task_title": cell.task.title,
        "condition_title": cell.condition.title if cell.condition is not None else None,
        "level_title": (cell.level.title if cell.condition is not None
                        and cell.level.id != cell.condition.id else None),
        "instruction": cell.task.instruction, "setup": setup_text(cell, trial.initial),
        "score": score_spec(cell.score), "failure_tags": list(protocol.failure_tags),
    }


def api_score(spec: ScoreSpec, outcome: Outcome | m.Outcome) -> Any:
    """The API's form of a score: a bool (binary), an int (rings), a list of bools (stages)."""
    if spec.kind == "rings":
        return outcome.score
    if spec.kind == "stages":
        stages = outcome.stages
        return [bool(s.passed) if isinstance(s, m.OutcomeStage) else bool(s) for s in stages]
    return bool(outcome.success)


def as_outcome(row: m.Outcome, kind: str = "stages") -> Outcome:
    """The stored row as an Outcome; its stage rows are read only for a staged score."""
    stages = tuple(s.passed for s in row.stages) if kind == "stages" and row.stages else None
    return Outcome(success=row.success, score=row.score, stages=stages,
                   tags=tuple(row.tags or ()), notes=row.notes or "", extra=dict(row.extra or {}))


def outcome_json(protocol: Protocol, trial: m.Trial, row: m.Outcome) -> dict:
    """A stored outcome as the API returns it (and the page's "saved" echo shows it)."""
    spec = cell_of(protocol, trial).score
    out = as_outcome(row, spec.kind)
    extra = out.extra
    return {"trial": trial.id, "code": trial.code, "version": row.version, "kind": spec.kind,
            "score": api_score(spec, out), "summary": describe_score(spec, out),
            "tags": list(out.tags), "notes": out.notes, "duration_s": extra.get("duration_s"),
            "key": extra.get("key"), "operator": row.operator,
            "recorded_at": row.recorded_at.isoformat() + "Z"}


def parse_api_score(spec: ScoreSpec, score: Any) -> Outcome:
    """A JSON score for `spec`; a ScoreError (one line) for anything else."""
    if spec.kind == "binary":
        if isinstance(score, bool):
            return Outcome(success=score)
        if isinstance(score, str):
            return Outcome(success=parse_yes_no(score))
        raise ScoreError("a binary score is true or false")
    if spec.kind == "rings":
        if isinstance(score, bool) or not isinstance(score, int | str):
            raise ScoreError(f"a ring score is an integer 0..{spec.max}")
        return Outcome(score=parse_ring(spec, str(score)))
    if not isinstance(score, list):
        raise ScoreError(f"a staged score is a list of {len(spec.stages)} booleans "
                         f"({', '.join(spec.stages)})")
    values = [v if isinstance(v, bool) else parse_yes_no(str(v)) for v in score]
    return outcome_from_stages(spec, values)


def parse_tag_list(allowed: list[str], tags: list[str]) -> tuple[str, ...]:
    bad = [t for t in tags if not isinstance(t, str) or "," in t]
    if bad:
        raise ScoreError(f"unknown failure tag {bad[0]!r}; known: {', '.join(allowed)}")
    return parse_tags(allowed, ",".join(tags))


def parse_notes(notes: str) -> str:
    if len(notes) > NOTES_MAX:
        raise ScoreError(f"notes are {len(notes)} characters; at most {NOTES_MAX}")
    return notes.strip()


def parse_duration(value: Any) -> float | None:
    if value is None or value == "":
        return None
    try:
        d = float(value)
    except (TypeError, ValueError):
        raise ScoreError(f"duration_s must be a number of seconds, not {str(value)[:20]!r}") from None
    if not math.isfinite(d) or not 0 <= d <= 86400:
        raise ScoreError(f"duration_s must be 0..86400 seconds, not {value}")
    return round(d, 3)


def parse_form_score(spec: ScoreSpec, form) -> Outcome:
    """The page's inputs: success=y|n, score=N, stage_<name>=y|n in order; a stage after a
    failed one is recorded n whatever the form says (the page does not ask it)."""
    if spec.kind == "binary":
        raw = form.get("success") or ""
        if not raw:
            raise ScoreError("choose success or failure")
        return Outcome(success=parse_yes_no(raw))
    if spec.kind == "rings":
        return Outcome(score=parse_ring(spec, form.get("score") or ""))
    passed: list[bool] = []
    for stage in spec.stages:
        if passed and not passed[-1]:
            passed.append(False)
            continue
        raw = form.get(f"stage_{stage}") or ""
        if not raw:
            raise ScoreError(f"answer stage {stage!r} (y or n)")
        passed.append(parse_yes_no(raw))
    return outcome_from_stages(spec, passed)


def prefill(spec: ScoreSpec, outcome: Outcome | None) -> dict:
    """Form values from a previous (undone) outcome: what the page pre-selects."""
    if outcome is None:
        return {"tags": [], "notes": ""}
    vals: dict[str, Any] = {"tags": list(outcome.tags), "notes": outcome.notes}
    if spec.kind == "binary":
        vals["success"] = "y" if outcome.success else "n"
    elif spec.kind == "rings":
        vals["score"] = str(outcome.score)
    elif outcome.stages is not None:
        for name, p in zip(spec.stages, outcome.stages):
            vals[f"stage_{name}"] = "y" if p else "n"
    return vals
