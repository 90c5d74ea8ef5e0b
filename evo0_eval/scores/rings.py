"""`kind: rings`: the target-ring score, `max` for the innermost ring down to 1, 0 = failed
(not grasped). Reported as a mean (an ordinal score), never as a success rate."""

from __future__ import annotations

import re
from collections.abc import Set as AbstractSet
from typing import Any, Literal

from pydantic import Field, model_validator

from evo0_eval.scores.base import (
    Asker,
    Outcome,
    RowScore,
    ScoreError,
    ScoreSpec,
    keeps,
    or_keep,
    register,
)
from evo0_eval.textsafe import excerpt

_INTEGER = re.compile(r"-?[0-9]{1,9}")  # ASCII only: int() also takes '٣' and '1_0'


@register
class RingsScore(ScoreSpec):
    """Target-ring score: `max` for the innermost ring down to 1; 0 = failed (not grasped)."""

    ordinal = True

    kind: Literal["rings"]
    max: int = Field(5, strict=True, ge=1, le=10)
    labels: dict[int, str] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _labels_in_range(self) -> RingsScore:
        bad = sorted(k for k in self.labels if not 0 <= k <= self.max)
        if bad:
            raise ValueError(f"ring label {bad[0]} is outside 0..{self.max}")
        return self

    @property
    def metrics(self) -> tuple[str, ...]:
        return ("score",)

    @property
    def max_score(self) -> int | None:
        return self.max

    def parse_ring(self, text: str) -> int:
        t = text.strip()
        if not t:
            raise ScoreError(f"enter a ring score 0..{self.max}")
        # ASCII digits only: int() would also take '５', Arabic-Indic digits, '+3' and '1_0'.
        if not (t.isascii() and t.isdigit() and len(t) <= 3):
            raise ScoreError(f"ring score must be an integer 0..{self.max}, not {excerpt(t)}")
        value = int(t)
        if not 0 <= value <= self.max:
            raise ScoreError(f"ring score {value} is outside 0..{self.max}")
        return value

    def parse_text(self, text: str) -> Outcome:
        return Outcome(score=self.parse_ring(text))

    def ask(self, term: Asker, previous: Outcome | None = None) -> Outcome:
        for ring in range(self.max, -1, -1):
            if ring in self.labels:
                term.say(f"  {ring} = {self.labels[ring]}")
        old = None if previous is None else previous.score
        return Outcome(
            score=term.ask_until(
                f"ring score [0-{self.max}]{keeps(old)} >", or_keep(self.parse_ring, old)
            )
        )

    def check(self, outcome: Outcome) -> None:
        if outcome.score is None or not 0 <= outcome.score <= self.max:
            raise ScoreError(f"ring score must be in 0..{self.max}, got {outcome.score}")
        if outcome.stages is not None:
            raise ScoreError("a ring score has no stages")

    def describe(self, outcome: Outcome) -> str:
        return f"{outcome.score}/{self.max}"

    def full_marks(self, outcome: Outcome) -> bool:
        return outcome.score == self.max

    def from_checks(self, checks: dict[str, Any], **kw: Any) -> Outcome:
        return Outcome(score=int(checks["ring"]), **kw)

    def scene_problem(self, scene: str, checks: AbstractSet[str], config: Any) -> str | None:
        if "ring" not in checks:
            return f"scene {scene!r} cannot score rings"
        if len(config.rings_mm) != self.max:  # a scene with a ring check has rings_mm
            return f"rings_mm has {len(config.rings_mm)} rings but the score max is {self.max}"
        return None

    def from_row(self, row: RowScore) -> dict[str, Any]:
        if not _INTEGER.fullmatch(row.score):
            shown = repr(row.score)
            shown = shown if len(shown) <= 40 else shown[:39] + "…"
            raise ScoreError(f"ring score must be an integer 0..{self.max}, not {shown}")
        if row.success:
            raise ScoreError("a ring score has no success column")
        return {"score": int(row.score)}

    def web_spec(self) -> dict[str, Any]:
        return {
            **super().web_spec(),
            "max": self.max,
            "labels": {str(k): v for k, v in sorted(self.labels.items())},
        }

    def api_value(self, outcome: Outcome) -> Any:
        return outcome.score

    def parse_api(self, value: Any) -> Outcome:
        if isinstance(value, bool) or not isinstance(value, int | str):
            raise ScoreError(f"a ring score is an integer 0..{self.max}")
        return Outcome(score=self.parse_ring(str(value)))

    # parse_form: the base's (the `score` input through parse_text) is this kind's radio group.

    def prefill(self, outcome: Outcome) -> dict[str, str]:
        return {"score": str(outcome.score)}
