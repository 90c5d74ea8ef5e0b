"""What a protocol runs: its tasks (instruction, trials, score, initial conditions) and the
conditions and levels each task runs under, with the instruction a condition or level may
put in place of the task's (checked here, since `Cell.instruction` formats it).
"""

from __future__ import annotations

from typing import Any

from pydantic import Field, field_validator, model_validator

from evo0_eval.ids import Ident
from evo0_eval.ids import first_duplicate as _first_duplicate
from evo0_eval.protocol.analysis_plan import Stopping
from evo0_eval.protocol.fields import Model, Score
from evo0_eval.scores import BinaryScore
from evo0_eval.textsafe import has_nul


class Task(Model):
    id: Ident
    title: str
    instruction: str
    trials: int = Field(
        strict=True, ge=1, le=10_000, description="Trials per policy in every cell of this task"
    )
    score: Score = Field(default_factory=BinaryScore)
    setup: str = ""
    initial_conditions: list[str] | None = Field(
        None, description="Labels of the initial conditions (e.g. sticker numbers); one per trial"
    )
    stopping: Stopping | None = Field(None, description="Overrides the protocol's stopping")
    reference_photo: str | None = Field(
        None,
        min_length=1,
        max_length=4096,
        description="The rig as it should look (an image, relative to the file that declares "
        "it): `check --rig` compares the camera's current frame with it",
    )
    sim: dict[str, Any] | None = None

    @model_validator(mode="after")
    def _initials_match_trials(self) -> Task:
        ic = self.initial_conditions
        if ic is not None:
            if len(ic) != self.trials:
                raise ValueError(
                    f"initial_conditions has {len(ic)} labels but trials is {self.trials}"
                )
            dup = _first_duplicate(ic)
            if dup:
                raise ValueError(f"duplicate initial condition {dup!r}")
        return self

    def initial_labels(self) -> list[str]:
        return (
            list(self.initial_conditions)
            if self.initial_conditions
            else [str(i + 1) for i in range(self.trials)]
        )


INSTRUCTION_FIELD = "instruction"  # the placeholder a level's instruction may use
MAX_INSTRUCTION = 2000


def _instruction_field(under: str) -> Any:
    return Field(
        None,
        min_length=1,
        max_length=MAX_INSTRUCTION,
        description=f"The instruction {under} (a paraphrase, distractor words, another "
        "language), in place of the task's; {instruction} stands for the task's own",
    )


def _check_instruction(v: str | None) -> str | None:
    """Checked here, not only by the loader: `Cell.instruction` formats it, so a stray
    placeholder must never reach a trial (a pinned protocol is rebuilt without the loader)."""
    from evo0_eval.protocol.templates import template_problem

    if v is None:
        return v
    if not v.strip() or has_nul(v):
        raise ValueError("instruction must be visible text (not blank, no NUL character)")
    problem = template_problem(v, (INSTRUCTION_FIELD,))
    if problem:
        raise ValueError(f"instruction: {problem}")
    return v


class Level(Model):
    id: Ident
    title: str
    setup: str = ""
    magnitude: float | None = Field(None, strict=True, allow_inf_nan=False)
    unit: str | None = None
    instruction: str | None = _instruction_field("under this level")
    sim: dict[str, Any] | None = None

    _visible_instruction = field_validator("instruction")(_check_instruction)


class Condition(Model):
    id: Ident
    title: str
    score: Score | None = Field(None, description="Overrides the task's score under this condition")
    setup: str = ""
    tasks: list[Ident] | None = Field(
        None, description="Tasks run under this condition (default all)"
    )
    levels: list[Level] = Field(default_factory=list)
    instruction: str | None = _instruction_field(
        "under this condition (its levels' default; a level's own wins)"
    )
    sim: dict[str, Any] | None = None

    _visible_instruction = field_validator("instruction")(_check_instruction)

    @field_validator("levels")
    @classmethod
    def _unique_levels(cls, v: list[Level]) -> list[Level]:
        dup = _first_duplicate([lv.id for lv in v])
        if dup:
            raise ValueError(f"duplicate level id {dup!r}")
        return v

    def effective_levels(self) -> list[Level]:
        """A condition without levels has one implicit level named after it."""
        if self.levels:
            return list(self.levels)
        return [Level(id=self.id, title=self.title, setup=self.setup, sim=self.sim)]
