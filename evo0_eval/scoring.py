"""Outcomes and the rules that make them valid for a score kind; pure, shared by every backend."""

from __future__ import annotations

from dataclasses import dataclass, field

from evo0_eval.protocol.schema import BinaryScore, RingsScore, StagesScore
from evo0_eval.textsafe import excerpt

ScoreSpec = BinaryScore | RingsScore | StagesScore

YES = {"y", "yes", "1", "true", "pass", "success"}
NO = {"n", "no", "0", "false", "fail", "failure"}


class ScoreError(ValueError):
    """An answer or outcome that does not fit the score kind."""


@dataclass(frozen=True)
class Outcome:
    """One scored trial. `success` is the overall binary result (None for ring scores),
    `score` the ring score, `stages` the per-stage results in protocol order."""

    success: bool | None = None
    score: int | None = None
    stages: tuple[bool, ...] | None = None
    tags: tuple[str, ...] = ()
    notes: str = ""
    extra: dict = field(default_factory=dict)


def parse_yes_no(text: str) -> bool:
    t = text.strip().lower()
    if t in YES:
        return True
    if t in NO:
        return False
    raise ScoreError(f"answer y or n, not {excerpt(text.strip())}" if text.strip() else "answer y or n")


def parse_ring(spec: RingsScore, text: str) -> int:
    t = text.strip()
    if not t:
        raise ScoreError(f"enter a ring score 0..{spec.max}")
    # ASCII digits only: int() would also take '５', Arabic-Indic digits, '+3' and '1_0'.
    if not (t.isascii() and t.isdigit() and len(t) <= 3):
        raise ScoreError(f"ring score must be an integer 0..{spec.max}, not {excerpt(t)}")
    value = int(t)
    if not 0 <= value <= spec.max:
        raise ScoreError(f"ring score {value} is outside 0..{spec.max}")
    return value


def parse_tags(allowed: list[str], text: str) -> tuple[str, ...]:
    tags = tuple(dict.fromkeys(t.strip() for t in text.split(",") if t.strip()))
    unknown = [t for t in tags if t not in allowed]
    if unknown:
        from evo0_eval.protocol.suggest import did_you_mean

        hint = did_you_mean(unknown[0], allowed) if len(unknown[0]) <= 64 else ""
        known = ", ".join(allowed) or "(none defined)"
        raise ScoreError(f"unknown failure tag {excerpt(unknown[0])}{hint}; known: {known}")
    return tags


def outcome_from_stages(spec: StagesScore, passed: list[bool], **kw) -> Outcome:
    check_stage_order(spec, passed)
    return Outcome(success=passed[-1], stages=tuple(passed), **kw)


def check_stage_order(spec: StagesScore, passed: list[bool] | tuple[bool, ...]) -> None:
    if len(passed) != len(spec.stages):
        raise ScoreError(f"expected {len(spec.stages)} stage results ({', '.join(spec.stages)})")
    for i in range(1, len(passed)):
        if passed[i] and not passed[i - 1]:
            raise ScoreError(
                f"stage {spec.stages[i]!r} cannot succeed when {spec.stages[i - 1]!r} failed"
            )


def parse_score_text(spec: ScoreSpec, text: str) -> Outcome:
    """One-string score form used by `amend --score` and imports: y|n, an integer, or y,n,... ."""
    if isinstance(spec, BinaryScore):
        return Outcome(success=parse_yes_no(text))
    if isinstance(spec, RingsScore):
        return Outcome(score=parse_ring(spec, text))
    parts = [p for p in text.replace(";", ",").split(",")]
    values = []
    for p in parts:
        _, _, v = p.rpartition("=")
        values.append(parse_yes_no(v))
    return outcome_from_stages(spec, values)


def validate_outcome(spec: ScoreSpec, outcome: Outcome, allowed_tags: list[str]) -> None:
    """Raise ScoreError unless `outcome` is well-formed for `spec` (used by sim and import)."""
    if isinstance(spec, BinaryScore):
        if outcome.success is None or outcome.score is not None or outcome.stages is not None:
            raise ScoreError("a binary score needs success and nothing else")
    elif isinstance(spec, RingsScore):
        if outcome.score is None or not 0 <= outcome.score <= spec.max:
            raise ScoreError(f"ring score must be in 0..{spec.max}, got {outcome.score}")
        if outcome.stages is not None:
            raise ScoreError("a ring score has no stages")
    else:
        if outcome.stages is None:
            raise ScoreError("a staged score needs its stages")
        check_stage_order(spec, outcome.stages)
        if outcome.success != outcome.stages[-1]:
            raise ScoreError("overall success must equal the last stage")
    unknown = [t for t in outcome.tags if t not in allowed_tags]
    if unknown:
        raise ScoreError(f"unknown failure tag {unknown[0]!r}")


def describe_score(spec: ScoreSpec, outcome: Outcome) -> str:
    if isinstance(spec, RingsScore):
        return f"{outcome.score}/{spec.max}"
    if isinstance(spec, StagesScore) and outcome.stages is not None:
        return ", ".join(f"{s}={'y' if p else 'n'}" for s, p in zip(spec.stages, outcome.stages))
    return "success" if outcome.success else "failure"
