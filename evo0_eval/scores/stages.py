"""`kind: stages`: ordered stages (e.g. picked, placed); overall success is the last stage,
and a stage cannot pass after an earlier one failed. Reported as one rate per stage."""

from __future__ import annotations

from collections.abc import Mapping
from collections.abc import Set as AbstractSet
from typing import Any, Literal

from pydantic import Field, field_validator

from evo0_eval.ids import Ident, first_duplicate
from evo0_eval.scores.base import (
    Asker,
    Outcome,
    RowScore,
    ScoreError,
    ScoreSpec,
    keeps,
    or_keep,
    parse_yes_no,
    register,
)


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
            raise ScoreError(
                f"expected {len(self.stages)} stage results ({', '.join(self.stages)})"
            )
        for i in range(1, len(passed)):
            if passed[i] and not passed[i - 1]:
                raise ScoreError(
                    f"stage {self.stages[i]!r} cannot succeed when {self.stages[i - 1]!r} failed"
                )

    def outcome(self, passed: list[bool], **kw: Any) -> Outcome:
        self.check_order(passed)
        return Outcome(success=passed[-1], stages=tuple(passed), **kw)

    def parse_text(self, text: str) -> Outcome:
        """`y,n` or `picked=y;placed=n`: one answer per stage, names ignored."""
        return self.outcome(
            [parse_yes_no(p.rpartition("=")[2]) for p in text.replace(";", ",").split(",")]
        )

    def ask(self, term: Asker, previous: Outcome | None = None) -> Outcome:
        olds = list(previous.stages) if previous is not None and previous.stages else []
        passed: list[bool] = []
        for i, stage in enumerate(self.stages):
            if passed and not passed[-1]:
                passed.append(False)  # a later stage cannot succeed after a failed one
                term.say(f"{stage}: n (an earlier stage failed)")
                continue
            old = olds[i] if i < len(olds) else None
            passed.append(
                term.ask_until(f"{stage}? [y/n]{keeps(old)} >", or_keep(parse_yes_no, old))
            )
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

    def from_checks(self, checks: dict[str, Any], **kw: Any) -> Outcome:
        passed, ok = [], True
        for stage in self.stages:  # a stage cannot pass after an earlier one failed
            ok = ok and bool(checks[stage])
            passed.append(ok)
        return self.outcome(passed, **kw)

    def scene_problem(self, scene: str, checks: AbstractSet[str], config: Any) -> str | None:
        bad = [s for s in self.stages if s not in checks]
        return (
            (
                f"scene {scene!r} cannot score stage {bad[0]!r} (it can: "
                f"{', '.join(sorted(checks - {'ring'}))})"
            )
            if bad
            else None
        )

    def from_row(self, row: RowScore) -> dict[str, Any]:
        stages = row.stage_results(row.stages, list(self.stages))
        return {
            "stages": stages,
            "success": row.flag(row.success, "success") if row.success else stages[-1],
        }

    def web_spec(self) -> dict[str, Any]:
        return {**super().web_spec(), "stages": list(self.stages)}

    def api_value(self, outcome: Outcome) -> Any:
        return [bool(s) for s in outcome.stages or ()]

    def parse_api(self, value: Any) -> Outcome:
        if not isinstance(value, list):
            raise ScoreError(
                f"a staged score is a list of {len(self.stages)} booleans "
                f"({', '.join(self.stages)})"
            )
        return self.outcome([v if isinstance(v, bool) else parse_yes_no(str(v)) for v in value])

    def parse_form(self, form: Mapping[str, Any]) -> Outcome:
        """stage_<name>=y|n in order; a stage after a failed one is recorded n whatever the
        form says (the page does not ask it)."""
        passed: list[bool] = []
        for stage in self.stages:
            if passed and not passed[-1]:
                passed.append(False)
                continue
            raw = form.get(f"stage_{stage}") or ""
            if not raw:
                raise ScoreError(f"answer stage {stage!r} (y or n)")
            passed.append(parse_yes_no(raw))
        return self.outcome(passed)

    def prefill(self, outcome: Outcome) -> dict[str, str]:
        if outcome.stages is None:
            return {}
        return {f"stage_{name}": "y" if p else "n" for name, p in zip(self.stages, outcome.stages)}
