"""Outcomes and the rules that make them valid for a score kind; pure, shared by every backend.

Each kind's rules live with its spec in `evo0_eval/scores/`; these functions are the stable
names the rest of the code (and older callers) use, and hold what is common to every kind:
failure tags.
"""

from __future__ import annotations

from evo0_eval.scores import RingsScore, ScoreSpec, StagesScore
from evo0_eval.scores.base import NO, YES, Outcome, ScoreError, parse_yes_no
from evo0_eval.textsafe import excerpt

__all__ = [
    "NO",
    "YES",
    "Outcome",
    "ScoreError",
    "ScoreSpec",
    "check_stage_order",
    "describe_score",
    "outcome_from_stages",
    "parse_ring",
    "parse_score_text",
    "parse_tags",
    "parse_yes_no",
    "validate_outcome",
]


def parse_ring(spec: RingsScore, text: str) -> int:
    return spec.parse_ring(text)


def parse_tags(allowed: list[str], text: str) -> tuple[str, ...]:
    tags = tuple(dict.fromkeys(t.strip() for t in text.split(",") if t.strip()))
    unknown = [t for t in tags if t not in allowed]
    if unknown:
        from evo0_eval.suggest import did_you_mean

        hint = did_you_mean(unknown[0], allowed) if len(unknown[0]) <= 64 else ""
        known = ", ".join(allowed) or "(none defined)"
        raise ScoreError(f"unknown failure tag {excerpt(unknown[0])}{hint}; known: {known}")
    return tags


def outcome_from_stages(spec: StagesScore, passed: list[bool], **kw) -> Outcome:
    return spec.outcome(passed, **kw)


def check_stage_order(spec: StagesScore, passed: list[bool] | tuple[bool, ...]) -> None:
    spec.check_order(passed)


def parse_score_text(spec: ScoreSpec, text: str) -> Outcome:
    """One-string score form used by `amend --score` and imports: y|n, an integer, or y,n,... ."""
    return spec.parse_text(text)


def validate_outcome(spec: ScoreSpec, outcome: Outcome, allowed_tags: list[str]) -> None:
    """Raise ScoreError unless `outcome` is well-formed for `spec` (used by sim and import)."""
    spec.check(outcome)
    unknown = [t for t in outcome.tags if t not in allowed_tags]
    if unknown:
        raise ScoreError(f"unknown failure tag {unknown[0]!r}")


def describe_score(spec: ScoreSpec, outcome: Outcome) -> str:
    return spec.describe(outcome)
