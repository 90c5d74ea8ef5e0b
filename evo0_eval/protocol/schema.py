"""Typed protocol model: every key is declared, unknown keys are errors.

The model is the single source of truth for the YAML format and its JSON Schema.
`sim:` blocks are carried as opaque mappings here; the sim backend validates them. This
module holds the whole `Protocol`, its cross-checks and the `Cell` it expands into; its
parts live by meaning: the base model and registry-built field types in `protocol.fields`,
tasks, conditions and levels in `protocol.tasks`, policies and the executor in
`protocol.arms`, the stopping rule and the pre-registered analysis in
`protocol.analysis_plan`.
"""

from __future__ import annotations

from functools import cached_property
from typing import Any, Final, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    SerializerFunctionWrapHandler,
    field_validator,
    model_serializer,
    model_validator,
)

from evo0_eval.ids import ID_PATTERN, Ident
from evo0_eval.ids import first_duplicate as _first_duplicate
from evo0_eval.protocol.analysis_plan import Analysis, Stopping
from evo0_eval.protocol.arms import Executor, Policies
from evo0_eval.protocol.cellkey import CellKey
from evo0_eval.protocol.fields import Model
from evo0_eval.protocol.identity import Identity
from evo0_eval.protocol.record import Record
from evo0_eval.protocol.safety import Safety
from evo0_eval.protocol.stopping_rules import rule_names, stopping_rule
from evo0_eval.protocol.sweeps import Sweep, expand, sweep_errors
from evo0_eval.protocol.tasks import INSTRUCTION_FIELD, Condition, Level, Task
from evo0_eval.scores import BinaryScore, RingsScore, ScoreSpec, StagesScore

__all__ = [
    "ID_PATTERN",
    "SCHEMA_VERSION",
    "BinaryScore",
    "Cell",
    "CellKey",
    "Ident",
    "Protocol",
    "Record",
    "RingsScore",
    "ScoreSpec",
    "StagesScore",
]

SCHEMA_VERSION: Final = 1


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
