"""Typed protocol model: every key is declared, unknown keys are errors.

The model is the single source of truth for the YAML format and its JSON Schema.
`sim:` blocks are carried as opaque mappings here; the sim backend validates them.
"""

from __future__ import annotations

from functools import cached_property
from typing import TYPE_CHECKING, Annotated, Any, Final, Literal, Union

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PrivateAttr,
    SerializerFunctionWrapHandler,
    field_validator,
    model_serializer,
    model_validator,
)

from evo0_eval.ids import ID_PATTERN, Ident
from evo0_eval.ids import first_duplicate as _first_duplicate
from evo0_eval.protocol.cellkey import CellKey
from evo0_eval.protocol.identity import Identity
from evo0_eval.protocol.record import Record
from evo0_eval.protocol.safety import Safety
from evo0_eval.protocol.stopping_rules import rule_names, stopping_rule
from evo0_eval.protocol.sweeps import Sweep, expand, sweep_errors
from evo0_eval.scores import BinaryScore, RingsScore, ScoreSpec, StagesScore, spec_classes
from evo0_eval.textsafe import has_nul

__all__ = [
    "ID_PATTERN",
    "SCHEMA_VERSION",
    "BinaryScore",
    "Cell",
    "CellKey",
    "Condition",
    "Executor",
    "Ident",
    "Level",
    "Policies",
    "Protocol",
    "Record",
    "RingsScore",
    "Score",
    "ScoreSpec",
    "StagesScore",
    "Task",
]

SCHEMA_VERSION: Final = 1


class Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


# The union is built from the registry: a new kind in evo0_eval/scores/ joins it unedited.
if TYPE_CHECKING:  # a union built at run time is no static type; every kind is a ScoreSpec
    Score = ScoreSpec
else:
    Score = Annotated[Union[spec_classes()], Field(discriminator="kind")]  # noqa: UP007  a tuple of classes: only Union[] takes it


# The rule names come from the registry (protocol.stopping_rules): a new rule joins unedited.
if TYPE_CHECKING:
    RuleName = str
else:
    RuleName = Literal[rule_names()]


class Stopping(Model):
    """Sequential stopping of a cell, declared before trial 1 (see stats/sequential.py): a
    rule of `protocol.stopping_rules` (`anytime`: calibrated mixture e-value;
    `group-sequential`: Lan-DeMets spending; `curtail`: the fixed sign test, curtailed;
    `betting`: betting e-process on the partial-credit score differences; `none`)."""

    rule: RuleName = "none"
    alpha: float = Field(
        0.05,
        strict=False,
        gt=0,
        lt=0.5,
        allow_inf_nan=False,
        description="Two-sided, per cell (Bonferroni over the family)",
    )
    n_max: int | None = Field(
        None, strict=True, ge=2, le=10_000, description="Pairs per cell (at most the task's trials)"
    )
    futility: bool = Field(True, strict=True)
    looks: list[Annotated[float, Field(gt=0, le=1, allow_inf_nan=False)]] | None = Field(
        None, description="group-sequential only: information fractions of the looks"
    )
    spending: Literal["obrien-fleming", "pocock"] = "obrien-fleming"
    scope: Literal["cell", "primary"] = "cell"

    @field_validator("rule", mode="before")
    @classmethod
    def _known_rule(cls, v: Any) -> Any:
        """An unknown rule is one line with a did-you-mean (the registry's), not a list."""
        if isinstance(v, str):
            stopping_rule(v)
        return v

    @property
    def active(self) -> bool:
        """Whether the rule ever stops a cell (`none` does not)."""
        return stopping_rule(self.rule).active

    @model_validator(mode="after")
    def _looks(self) -> Stopping:
        if self.looks is not None:
            if not stopping_rule(self.rule).takes_looks:
                takers = [r for r in rule_names() if stopping_rule(r).takes_looks]
                raise ValueError(f"looks are for rule: {' or '.join(takers)} only")
            if list(self.looks) != sorted(set(self.looks)):
                raise ValueError("looks must be increasing information fractions, e.g. [0.5, 1.0]")
        return self

    def look_fractions(self) -> tuple[float, ...]:
        fr = tuple(self.looks) if self.looks else (0.5, 1.0)
        return fr if fr[-1] == 1.0 else (*fr, 1.0)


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


class Policies(Model):
    baseline: Ident
    compare: list[Ident] = Field(min_length=1)
    # compare with `sweeps:` expanded (set by Protocol; the fields stay as written)
    _expanded: tuple[str, ...] | None = PrivateAttr(default=None)

    @model_validator(mode="after")
    def _distinct(self) -> Policies:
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


EXECUTOR_FIELDS = ("policy", "task", "condition", "level", "initial", "trial")


class Executor(Model):
    """A command run for each operator trial (e.g. the robot-side policy launcher).
    Arguments are a list, never a shell line; `{policy}`, `{task}`, `{condition}`, `{level}`,
    `{initial}` and `{trial}` are substituted in each argument and in `artifact`."""

    command: list[str] = Field(min_length=1)
    artifact: str | None = Field(None, description="Path template of a file the command writes")
    timeout_s: float = Field(900, strict=True, gt=0, allow_inf_nan=False)

    @model_validator(mode="after")
    def _known_placeholders(self) -> Executor:
        from evo0_eval.protocol.templates import template_problem

        for text in [*self.command, self.artifact or ""]:
            problem = template_problem(text, EXECUTOR_FIELDS)
            if problem:
                raise ValueError(f"{problem} (in executor)")
        return self


class PrimaryCell(Model):
    """One cell named as a primary endpoint (condition and level left out on a task table)."""

    task: Ident
    condition: Ident | None = None
    level: Ident | None = None


class Analysis(Model):
    """The pre-registered analysis: what the report tests and how it adjusts, fixed before
    trial 1 so no choice depends on the data. Absent, the defaults give today's report."""

    alpha: float = Field(0.05, strict=False, gt=0, lt=1, allow_inf_nan=False)
    primary: Literal["pooled", "cells"] | list[PrimaryCell] = Field(
        "pooled", description="pooled (stratified test over binary cells) | cells | a list of cells"
    )
    family: Literal["table", "protocol"] = Field(
        "table", description="Holm family: every planned comparison of the table | of the protocol"
    )
    paired: Literal["auto", "yes", "no", "off"] = Field(
        "auto",
        description="the primary is a stratified paired test (exact McNemar over the pairs) "
        "and cells get paired tests: auto = when the design records pairs (shared initial "
        "conditions), yes = always (no pairs: no primary test), no (or off) = never",
    )
    comparisons: Literal["baseline", "all-pairs"] = "baseline"
    common_random_numbers: bool = Field(
        False,
        strict=True,
        description="sim: cells share episode noise (then strata are not independent)",
    )
    stratify: Literal["station"] | None = Field(
        None, description="station: also a station-stratified CMH per compared policy"
    )
    equivalence_margin: float | None = Field(
        None,
        strict=False,
        gt=0,
        lt=1,
        allow_inf_nan=False,
        description="reproduction check (report --reference): equivalent = the rate within "
        "+- this many rate points of the published one (unset: 0.15)",
    )
    sim_twin: int | None = Field(
        None,
        strict=True,
        ge=1,
        description="campaign id of the sim twin: the report adds sim-assisted (PPI++) "
        "intervals, labelled exploratory (as `report --sim-twin`)",
    )
    primary_rater: str = Field(
        "operator",
        min_length=1,
        max_length=64,
        pattern=r"^\S(.*\S)?$",
        description="whose scores the analysis uses: operator (the scores typed during the "
        "run) or a second rater's name (`evo0-eval review --rater NAME`); trials that rater "
        "has not reviewed are left out of the analysis, and the report says how many",
    )

    @field_validator("paired", mode="before")
    @classmethod
    def _yaml_booleans(cls, v: Any) -> Any:
        """YAML 1.1 reads a bare `yes`/`no` as a boolean: take it as the word it was."""
        return {True: "yes", False: "no"}.get(v, v) if isinstance(v, bool) else v

    @model_serializer(mode="wrap")
    def _drop_unset_stratify(self, handler: SerializerFunctionWrapHandler) -> Any:
        """Left out while unset, so a protocol with an `analysis:` block written before
        `stratify` existed keeps its canonical JSON (and its campaigns' sha256)."""
        data = handler(self)
        for key in ("stratify", "equivalence_margin", "sim_twin"):  # added after the first release
            if isinstance(data, dict) and key in data and data[key] is None:
                data.pop(key)
        if isinstance(data, dict) and data.get("primary_rater") == "operator":
            data.pop("primary_rater")  # the default: canonical JSON (and sha256) as before
        return data


class Protocol(Model):
    schema_version: Literal[1] = Field(SCHEMA_VERSION, description="Protocol format version")
    name: Ident
    version: str = Field(min_length=1, description="Protocol revision; bump it when you edit")
    description: str = ""
    seed: int = Field(0, strict=True, ge=0, le=2**63 - 1)
    policies: Policies
    sweeps: list[Sweep] = Field(default_factory=list, description="Policy parameter sweeps")
    blinding: bool = Field(True, strict=True)
    failure_tags: list[Ident] = Field(default_factory=list)
    ask_tags: Literal["on_failure", "always"] = Field(
        "on_failure",
        description="When the operator is asked for failure tags: after a "
        "trial that was not a full success (default), or always",
    )
    tasks: list[Task] = Field(min_length=1)
    conditions: list[Condition] = Field(default_factory=list)
    executor: Executor | None = None
    stopping: Stopping | None = None
    sim: dict[str, Any] | None = None
    analysis: Analysis = Field(default_factory=Analysis)
    identity: Identity | None = Field(
        None, description="Whether a policy server may change identity mid-campaign"
    )
    record: Record | None = Field(None, description="Keep each trial's episode (docs/episodes.md)")
    safety: Safety | None = Field(
        None, description="Limits the policy router holds every action chunk to (docs/safety.md)"
    )

    @model_serializer(mode="wrap")
    def _drop_new_defaults(self, handler: SerializerFunctionWrapHandler) -> Any:
        """`sweeps` and `analysis` are left out while at their defaults, so protocols written
        before they existed dump (and so hash) as before: campaigns keep their sha256."""
        data = handler(self)
        if isinstance(data, dict):
            if not self.sweeps:
                data.pop("sweeps", None)
            if self.analysis == Analysis():
                data.pop("analysis", None)
            if self.identity is None:
                data.pop("identity", None)
            if self.record is None:
                data.pop("record", None)
            if self.safety is None:
                data.pop("safety", None)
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
    def _cross_checks(self) -> Protocol:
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
        _check_stopping(self)
        if self.sweeps:  # unknown/duplicate sweeps: `sweep_errors` via the loader, with lines
            ok = [
                s
                for i, s in enumerate(self.sweeps)
                if i
                not in dict(
                    sweep_errors(self.policies.baseline, list(self.policies.compare), self.sweeps)
                )
            ]
            self.policies._expanded = tuple(expand(list(self.policies.compare), ok))
        if isinstance(self.analysis.primary, list):
            keys = {c.key for c in self.cells()}
            for pc in self.analysis.primary:
                if CellKey.of(pc) not in keys:
                    raise ValueError(
                        f"analysis.primary names no cell of this protocol: "
                        f"{pc.task}/{pc.condition}/{pc.level}"
                    )
        return self

    def stopping_for(self, task: Task) -> Stopping:
        """The task's stopping block wins over the protocol's; none means rule none."""
        return task.stopping or self.stopping or Stopping()

    def task(self, task_id: str) -> Task:
        return next(t for t in self.tasks if t.id == task_id)

    def condition(self, condition_id: str) -> Condition:
        return next(c for c in self.conditions if c.id == condition_id)

    def cells(self) -> list[Cell]:
        """Task × condition level, in declaration order."""
        return list(self._cell_index.values())

    def cell(self, key: tuple[str, str | None, str | None]) -> Cell:
        """The cell named by `key` (a CellKey or an equal plain tuple); KeyError if none."""
        try:
            return self._cell_index[key]
        except KeyError:
            raise KeyError(
                f"no cell {'/'.join(str(x) for x in key if x)} in protocol {self.name!r}"
            ) from None

    @cached_property
    def _cell_index(self) -> dict[tuple[str, str | None, str | None], Cell]:
        # Built once per instance (the model is frozen, so it cannot go stale); pydantic keeps
        # a cached_property out of the fields, the JSON and equality.
        return {c.key: c for c in self._build_cells()}

    def _build_cells(self) -> list[Cell]:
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
    def key(self) -> CellKey:
        return CellKey(
            self.task.id,
            self.condition.id if self.condition else None,
            self.level.id if self.level else None,
        )

    @property
    def instruction(self) -> str:
        """What the policy is told in this cell: the level's (or its condition's) instruction,
        with {instruction} replaced by the task's, else the task's own. Instruction levels are
        disturbances like any other, so the base condition's cells keep the task's words."""
        text = self.level.instruction if self.level is not None else None
        if text is None and self.condition is not None:
            text = self.condition.instruction
        if text is None:
            return self.task.instruction
        # the text passed template_problem with only {instruction} allowed (_check_instruction)
        return text.format_map({INSTRUCTION_FIELD: self.task.instruction})

    @property
    def score(self) -> ScoreSpec:
        if self.condition is not None and self.condition.score is not None:
            return self.condition.score
        return self.task.score


def _check_stopping(p: Protocol) -> None:
    """Cross-field stopping checks: a task's own n_max fits its trials (a top-level n_max is
    capped at each task's trials), the scope is declared once, and a
    ring-scored cell is not put on the two-proportion group-sequential statistic."""
    if any(t.stopping and t.stopping.scope == "primary" for t in p.tasks):
        raise ValueError("stopping scope: primary is declared at the top level only")
    if p.stopping and p.stopping.scope == "primary" and any(t.stopping for t in p.tasks):
        raise ValueError("with stopping scope: primary, tasks cannot declare their own stopping")
    for cell in p.cells():
        rule = p.stopping_for(cell.task)
        if not rule.active:
            continue
        if cell.task.stopping and rule.n_max is not None and rule.n_max > cell.task.trials:
            raise ValueError(
                f"stopping n_max {rule.n_max} exceeds task {cell.task.id!r}'s "
                f"{cell.task.trials} trials (pairs per cell)"
            )
        if not stopping_rule(rule.rule).stops_rings and cell.score.ordinal:
            others = " or ".join(f"rule: {r}" for r in rule_names() if stopping_rule(r).stops_rings)
            raise ValueError(
                f"task {cell.task.id!r} is ring-scored: {rule.rule} stopping cannot stop it "
                f"({stopping_rule(rule.rule).summary}); use {others}"
            )
