"""Report rows for robustness as degradation (JSON keys `degradation`, `interaction`):
plain data, like the rest of `report.model`. `report.tables.degradation` builds them."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from evo0_eval.report.jsonable import clean

DEGRADATION_KEYS = ("task", "condition", "level", "policy", "drop", "drop_ci_low", "drop_ci_high")
INTERACTION_KEYS = (
    "task",
    "condition",
    "level",
    "compared",
    "reference",
    "diff_in_drop",
    "p",
    "p_adjusted",
    "test",
)


@dataclass(frozen=True)
class DegradationRow:
    """One policy's drop from the base cell of its task (base rate minus disturbed rate, in
    0..1; positive: the disturbance hurt), Newcombe 95 % interval. `level` None: the family
    (condition) pooled over its levels."""

    table: str
    task: str
    condition: str
    level: str | None
    policy: str
    label: str
    drop: float | None
    drop_ci_low: float | None
    drop_ci_high: float | None
    k_base: int
    n_base: int
    k: int  # successes over the disturbed cell (or the family's levels)
    n: int

    def to_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in DEGRADATION_KEYS}
        d.update(
            table=self.table,
            label=self.label,
            k_base=self.k_base,
            n_base=self.n_base,
            k=self.k,
            n=self.n,
        )
        return clean(d)


@dataclass(frozen=True)
class InteractionRow:
    """The test of "compared degrades less (or more) than reference" at one level or for a
    pooled family: the difference of the two drops, the exact conditional p, its Holm
    adjustment over the table's interaction family, and the sentence that says it."""

    table: str
    task: str
    condition: str
    level: str | None
    compared: str
    reference: str
    diff_in_drop: float | None  # compared's drop minus reference's (negative: degraded less)
    p: float
    p_adjusted: float | None
    test: str
    paired: bool  # the test used the pairs (same initial condition, both policies)
    direction: int  # -1 / +1: compared degrades less / more on the test's scale, 0: neither
    levels: int  # disturbed levels pooled (1 for a level row)
    family: int = 0  # size of the Holm family
    text: str = ""  # the wording sentence (report.tables.degradation.sentence)

    def to_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in INTERACTION_KEYS}
        d.update(
            table=self.table,
            paired=self.paired,
            direction=self.direction,
            levels=self.levels,
            family=self.family,
            text=self.text,
        )
        return clean(d)
