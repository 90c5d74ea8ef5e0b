"""`kind: binary` (the default): one success / failure per trial."""

from __future__ import annotations

from collections.abc import Mapping
from collections.abc import Set as AbstractSet
from typing import Any, Literal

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
class BinaryScore(ScoreSpec):
    kind: Literal["binary"] = "binary"

    @property
    def metrics(self) -> tuple[str, ...]:
        return ("success",)

    def parse_text(self, text: str) -> Outcome:
        return Outcome(success=parse_yes_no(text))

    def ask(self, term: Asker, previous: Outcome | None = None) -> Outcome:
        old = None if previous is None else previous.success
        return Outcome(
            success=term.ask_until(f"success? [y/n]{keeps(old)} >", or_keep(parse_yes_no, old))
        )

    def check(self, outcome: Outcome) -> None:
        if outcome.success is None or outcome.score is not None or outcome.stages is not None:
            raise ScoreError("a binary score needs success and nothing else")

    def describe(self, outcome: Outcome) -> str:
        return "success" if outcome.success else "failure"

    def from_checks(self, checks: dict[str, Any], **kw: Any) -> Outcome:
        return Outcome(success=bool(checks["success"]), **kw)

    def scene_problem(self, scene: str, checks: AbstractSet[str], config: Any) -> str | None:
        return None if "success" in checks else f"scene {scene!r} needs a rings score"

    def from_row(self, row: RowScore) -> dict[str, Any]:
        if row.score or row.stages not in (None, "", {}):
            raise ScoreError("a binary score takes only success (y/n)")
        return {"success": row.flag(row.success, "success")}

    def parse_api(self, value: Any) -> Outcome:
        if isinstance(value, bool):
            return Outcome(success=value)
        if isinstance(value, str):
            return Outcome(success=parse_yes_no(value))
        raise ScoreError("a binary score is true or false")

    def parse_form(self, form: Mapping[str, Any]) -> Outcome:
        raw = form.get("success") or ""
        if not raw:
            raise ScoreError("choose success or failure")
        return Outcome(success=parse_yes_no(raw))

    def prefill(self, outcome: Outcome) -> dict[str, str]:
        return {"success": "y" if outcome.success else "n"}
