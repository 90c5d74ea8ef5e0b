"""`kind: stages`: ordered stages (e.g. picked, placed); overall success is the last stage,
and a stage cannot pass after an earlier one failed. Reported as one rate per stage."""

from __future__ import annotations

from typing import Any, Literal

from pydantic import Field, field_validator

from evo0_eval.ids import Ident, first_duplicate
from evo0_eval.scores.base import Asker, Outcome, RowScore, ScoreError, ScoreSpec, parse_yes_no, register


@register
class StagesScore(ScoreSpec):
    """Ordered stages; overall success is the last stage; a stage cannot pass after a failure."""

    per_stage = True

    kind: Literal["stages"]
    stages: list[Ident] = Field(min_length=1)

    @field_validator("stages")
    @classmethod
    def _unique(cls, v: list[str]) -> list[str]:
        dup = first_duplicate(v)
        if dup:
            raise ValueError(f"duplicate stage {dup!r}")
        return v

    @property
    def metrics(self) -> tuple[str, ...]:
        return tuple(self.stages)

    def stage_names(self) -> tuple[str, ...]:
        return tuple(self.stages)

    def check_order(self, passed: list[bool] | tuple[bool, ...]) -> None:
        if len(passed) != len(self.stages):
            raise ScoreError(f"expected {len(self.stages)} stage results ({', '.join(self.stages)})")
        for i in range(1, len(passed)):
            if passed[i] and not passed[i - 1]:
                raise ScoreError(
                    f"stage {self.stages[i]!r} cannot succeed when {self.stages[i - 1]!r} failed")

    def outcome(self, passed: list[bool], **kw: Any) -> Outcome:
        self.check_order(passed)
        return Outcome(success=passed[-1], stages=tuple(passed), **kw)

    def parse_text(self, text: str) -> Outcome:
        """`y,n` or `picked=y;placed=n`: one answer per stage, names ignored."""
        return self.outcome([parse_yes_no(p.rpartition("=")[2])
                             for p in text.replace(";", ",").split(",")])

    def ask(self, term: Asker) -> Outcome:
        passed: list[bool] = []
        for stage in self.stages:
            if passed and not passed[-1]:
                passed.append(False)  # a later stage cannot succeed after a failed one
                term.say(f"{stage}: n (an earlier stage failed)")
                continue
            passed.append(term.ask_until(f"{stage}? [y/n] >", parse_yes_no))
        return self.outcome(passed)

    def check(self, outcome: Outcome) -> None:
        if outcome.stages is None:
            raise ScoreError("a staged score needs its stages")
        self.check_order(outcome.stages)
        if outcome.success != outcome.stages[-1]:
            raise ScoreError("overall success must equal the last stage")

    def describe(self, outcome: Outcome) -> str:
        if outcome.stages is None:
            return "success" if outcome.success else "failure"
        return ", ".join(f"{s}={'y' if p else 'n'}" for s, p in zip(self.stages, outcome.stages))

    def from_checks(self, checks: dict, **kw: Any) -> Outcome:
        passed, ok = [], True
        for stage in self.stages:  # a stage cannot pass after an earlier one failed
            ok = ok and bool(checks[stage])
            passed.append(ok)
        return self.outcome(passed, **kw)

    def scene_problem(self, scene: str, checks: set[str], config: Any) -> str | None:
        bad = [s for s in self.stages if s not in checks]
        return (f"scene {scene!r} cannot score stage {bad[0]!r} (it can: "
                f"{', '.join(sorted(checks - {'ring'}))})") if bad else None

    def from_row(self, row: RowScore) -> dict[str, Any]:
        stages = row.stage_results(row.stages, list(self.stages))
        return {"stages": stages,
                "success": row.flag(row.success, "success") if row.success else stages[-1]}
