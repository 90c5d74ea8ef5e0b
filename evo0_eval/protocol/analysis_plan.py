"""The pre-registered analysis of a protocol: the sequential stopping rule of its cells
(`Stopping`) and what the report tests and how it adjusts (`Analysis`, `PrimaryCell`). Both
are fixed before trial 1, so no choice depends on the data.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import (
    Field,
    SerializerFunctionWrapHandler,
    field_validator,
    model_serializer,
    model_validator,
)

from evo0_eval.ids import Ident
from evo0_eval.protocol.fields import Model, RuleName
from evo0_eval.protocol.stopping_rules import rule_names, stopping_rule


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
