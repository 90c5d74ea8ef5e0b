"""Typed protocol model: every key is declared, unknown keys are errors.

The model is the single source of truth for the YAML format and its JSON Schema.
`sim:` blocks are carried as opaque mappings here; the sim backend validates them.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal, Union

from pydantic import (
    BaseModel, ConfigDict, Field, PrivateAttr, field_validator, model_serializer, model_validator,
)

from evo0_eval.protocol.sweeps import Sweep, expand, sweep_errors

SCHEMA_VERSION = 1
ID_PATTERN = r"^[A-Za-z0-9][A-Za-z0-9_.-]*$"

Ident = Annotated[str, Field(pattern=ID_PATTERN, max_length=64)]


class Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class BinaryScore(Model):
    kind: Literal["binary"] = "binary"


class RingsScore(Model):
    """Target-ring score: `max` for the innermost ring down to 1; 0 = failed (not grasped)."""

    kind: Literal["rings"]
    max: int = Field(5, strict=True, ge=1, le=10)
    labels: dict[int, str] = Field(default_factory=dict)

    @model_validator(mode="after")
    def _labels_in_range(self) -> "RingsScore":
        bad = sorted(k for k in self.labels if not 0 <= k <= self.max)
        if bad:
            raise ValueError(f"ring label {bad[0]} is outside 0..{self.max}")
        return self


class StagesScore(Model):
    """Ordered stages; overall success is the last stage; a stage cannot pass after a failure."""

    kind: Literal["stages"]
    stages: list[Ident] = Field(min_length=1)

    @field_validator("stages")
    @classmethod
    def _unique(cls, v: list[str]) -> list[str]:
        dup = _first_duplicate(v)
        if dup:
            raise ValueError(f"duplicate stage {dup!r}")
        return v


Score = Annotated[Union[BinaryScore, RingsScore, StagesScore], Field(discriminator="kind")]


class Task(Model):
    id: Ident
    title: str
    instruction: str
    trials: int = Field(strict=True, ge=1, le=10_000, description="Trials per policy in every cell of this task")
    score: Score = Field(default_factory=BinaryScore)
    setup: str = ""
    initial_conditions: list[str] | None = Field(
        None, description="Labels of the initial conditions (e.g. sticker numbers); one per trial"
    )
    sim: dict[str, Any] | None = None

    @model_validator(mode="after")
    def _initials_match_trials(self) -> "Task":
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
        return list(self.initial_conditions) if self.initial_conditions else [
            str(i + 1) for i in range(self.trials)
        ]


class Level(Model):
    id: Ident
    title: str
    setup: str = ""
    magnitude: float | None = Field(None, strict=True, allow_inf_nan=False)
    unit: str | None = None
    sim: dict[str, Any] | None = None


class Condition(Model):
    id: Ident
    title: str
    score: Score | None = Field(None, description="Overrides the task's score under this condition")
    setup: str = ""
    tasks: list[Ident] | None = Field(None, description="Tasks run under this condition (default all)")
    levels: list[Level] = Field(default_factory=list)
    sim: dict[str, Any] | None = None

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


class Policies(Model):
    baseline: Ident
    compare: list[Ident] = Field(min_length=1)
    # compare with `sweeps:` expanded (set by Protocol; the fields stay as written)
    _expanded: tuple[str, ...] | None = PrivateAttr(default=None)

    @model_validator(mode="after")
    def _distinct(self) -> "Policies":
        dup = _first_duplicate([self.baseline, *self.compare])
        if dup:
            raise ValueError(f"policy {dup!r} is listed twice (baseline and compare must differ)")
        return self

    @property
    def compared(self) -> list[str]:
        """The compared policies, sweep variants in place of their swept policy."""
        return list(self._expanded) if self._expanded is not None else list(self.compare)

    @property
    def all(self) -> list[str]:
        return [self.baseline, *self.compared]


class Analysis(Model):
    """How the report compares the policies: each against the baseline (the default), or
    every pair, with a compact letter display and a Bradley-Terry-Davidson ranking."""

    comparisons: Literal["baseline", "all-pairs"] = "baseline"


EXECUTOR_FIELDS = ("policy", "task", "condition", "level", "initial", "trial")


class Executor(Model):
    """A command run for each operator trial (e.g. the robot-side policy launcher).
    Arguments are a list, never a shell line; `{policy}`, `{task}`, `{condition}`, `{level}`,
    `{initial}` and `{trial}` are substituted in each argument and in `artifact`."""

    command: list[str] = Field(min_length=1)
    artifact: str | None = Field(None, description="Path template of a file the command writes")
    timeout_s: float = Field(900, strict=True, gt=0, allow_inf_nan=False)

    @model_validator(mode="after")
    def _known_placeholders(self) -> "Executor":
        from evo0_eval.protocol.templates import template_problem

        for text in [*self.command, self.artifact or ""]:
            problem = template_problem(text, EXECUTOR_FIELDS)
            if problem:
                raise ValueError(f"{problem} (in executor)")
        return self


class Protocol(Model):
    schema_version: Literal[1] = Field(SCHEMA_VERSION, description="Protocol format version")
    name: Ident
    version: str = Field(min_length=1, description="Protocol revision; bump it when you edit")
    description: str = ""
    seed: int = Field(0, strict=True, ge=0, le=2**63 - 1)
    policies: Policies
    sweeps: list[Sweep] = Field(default_factory=list, description="Policy parameter sweeps")
    analysis: Analysis = Field(default_factory=Analysis)
    blinding: bool = Field(True, strict=True)
    failure_tags: list[Ident] = Field(default_factory=list)
    tasks: list[Task] = Field(min_length=1)
    conditions: list[Condition] = Field(default_factory=list)
    executor: Executor | None = None
    sim: dict[str, Any] | None = None

    @model_serializer(mode="wrap")
    def _drop_new_defaults(self, handler):
        """`sweeps` and `analysis` are left out while at their defaults, so protocols written
        before they existed keep their canonical JSON and sha256."""
        data = handler(self)
        if not self.sweeps:
            data.pop("sweeps", None)
        if self.analysis == Analysis():
            data.pop("analysis", None)
        return data

    @field_validator("schema_version", mode="before")
    @classmethod
    def _version_is_int(cls, v: Any) -> Any:
        if type(v) is not int:  # Literal[1] alone would take True and 1.0
            raise ValueError("schema_version must be the integer 1")
        return v

    @field_validator("version", mode="before")
    @classmethod
    def _version_as_text(cls, v: Any) -> Any:
        return str(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v

    @model_validator(mode="after")
    def _cross_checks(self) -> "Protocol":
        for label, ids in (
            ("task id", [t.id for t in self.tasks]),
            ("condition id", [c.id for c in self.conditions]),
            ("failure tag", list(self.failure_tags)),
        ):
            dup = _first_duplicate(ids)
            if dup:
                raise ValueError(f"duplicate {label} {dup!r}")
        known = {t.id for t in self.tasks}
        for c in self.conditions:
            for t in c.tasks or []:
                if t not in known:
                    raise ValueError(f"condition {c.id!r} names unknown task {t!r}")
        if self.sweeps:  # unknown/duplicate sweeps: `sweep_errors` via the loader, with lines
            ok = [s for i, s in enumerate(self.sweeps) if i not in dict(
                sweep_errors(self.policies.baseline, list(self.policies.compare), self.sweeps))]
            self.policies._expanded = tuple(expand(list(self.policies.compare), ok))
        return self

    def task(self, task_id: str) -> Task:
        return next(t for t in self.tasks if t.id == task_id)

    def condition(self, condition_id: str) -> Condition:
        return next(c for c in self.conditions if c.id == condition_id)

    def cells(self) -> list["Cell"]:
        """Task × condition level, in declaration order."""
        if not self.conditions:
            return [Cell(task=t, condition=None, level=None) for t in self.tasks]
        out = []
        for c in self.conditions:
            for lv in c.effective_levels():
                for t in self.tasks:
                    if c.tasks is None or t.id in c.tasks:
                        out.append(Cell(task=t, condition=c, level=lv))
        return out


class Cell(BaseModel):
    """One task under one condition level; the unit of every comparison."""

    model_config = ConfigDict(frozen=True)
    task: Task
    condition: Condition | None
    level: Level | None

    @property
    def key(self) -> tuple[str, str | None, str | None]:
        return (self.task.id, self.condition.id if self.condition else None,
                self.level.id if self.level else None)

    @property
    def score(self) -> BinaryScore | RingsScore | StagesScore:
        if self.condition is not None and self.condition.score is not None:
            return self.condition.score
        return self.task.score


def _first_duplicate(items: list[str]) -> str | None:
    seen: set[str] = set()
    for item in items:
        if item in seen:
            return item
        seen.add(item)
    return None
