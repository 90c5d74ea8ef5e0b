"""The analysis rows of a table, as the JSON contract writes them: a cell's value and interval
(`CellRow`, with its published reference check), a comparison between two policies
(`ComparisonRow`) and a table's pooled test (`PooledRow`). Contract keys (other tools read
them) are the `*_KEYS` tuples; extra keys (`k`, `label`, `note`, ...) follow them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from evo0_eval.report.jsonable import clean

CELL_KEYS = (
    "table",
    "task",
    "condition",
    "level",
    "metric",
    "policy",
    "n",
    "value",
    "ci_low",
    "ci_high",
)
COMPARISON_KEYS = (
    "table",
    "task",
    "condition",
    "level",
    "metric",
    "policy",
    "baseline",
    "diff",
    "diff_ci_low",
    "diff_ci_high",
    "p_value",
    "p_adjusted",
    "test",
)
POOLED_KEYS = ("table", "policy", "baseline", "p_value", "test")


@dataclass(frozen=True)
class ReferenceCheck:
    """A published value next to this campaign's, with an exact consistency test."""

    source: str
    value: float | None
    k: int | None
    n: int | None
    p_value: float | None
    test: str
    diff: float | None = None  # campaign minus published
    diff_ci_low: float | None = None  # Newcombe 95 %
    diff_ci_high: float | None = None
    margin: float | None = None  # equivalence margin (rate points)
    tost_p: float | None = None
    tost_p_adjusted: float | None = None  # Holm across the table's checked cells
    verdict: str = ""  # equivalent | not shown equivalent | different | no test
    assumed_n: bool = False  # the published trial count is an assumption


@dataclass(frozen=True)
class CellRow:
    table: str
    task: str
    condition: str | None
    level: str | None
    metric: str  # "success", "score" (rings) or a stage name
    policy: str
    label: str  # the policy as shown; test doubles say so ("pi0 ← scripted:noisy")
    n: int  # valid, scored trials
    k: int | None  # successes; None for ring scores
    invalid: int
    pending: int
    value: float | None  # rate in 0..1, or mean ring score
    ci_low: float | None
    ci_high: float | None
    percent_of_max: float | None = None
    max_score: int | None = None
    note: str = ""
    reference: ReferenceCheck | None = None

    def to_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in CELL_KEYS}
        d.update(
            label=self.label, k=self.k, invalid=self.invalid, pending=self.pending, note=self.note
        )
        if self.metric == "score":
            d.update(percent_of_max=self.percent_of_max, max_score=self.max_score)
        if self.reference is not None:
            r = self.reference
            d.update(
                ref_source=r.source,
                ref_value=r.value,
                ref_k=r.k,
                ref_n=r.n,
                ref_p_value=r.p_value,
                ref_test=r.test,
                ref_diff=r.diff,
                ref_diff_ci_low=r.diff_ci_low,
                ref_diff_ci_high=r.diff_ci_high,
                ref_margin=r.margin,
                ref_tost_p=r.tost_p,
                ref_tost_p_adjusted=r.tost_p_adjusted,
                ref_verdict=r.verdict,
                ref_assumed_n=r.assumed_n,
            )
        return clean(d)


@dataclass(frozen=True)
class ComparisonRow:
    table: str
    task: str
    condition: str | None
    level: str | None
    metric: str
    policy: str
    baseline: str
    diff: float | None
    diff_ci_low: float | None
    diff_ci_high: float | None
    p_value: float | None
    p_adjusted: float | None
    test: str
    prob_better: float | None = None  # Beta(1,1) posterior P(policy beats baseline), unadjusted
    paired_p: float | None = None  # exact McNemar over pairs from the same initial condition
    paired_n: int | None = None
    paired_p_adjusted: float | None = None  # Holm over the family's McNemar p-values
    role: str = "secondary"  # primary | secondary | descriptive | exploratory
    in_family: bool = False  # planned: in the Holm family (p = 1 when untestable)
    p_source: str = "fixed-n"  # fixed-n | sequential (a stopping rule's own p) | descriptive
    p_in_family: float | None = None  # the p this row entered its Holm family with
    paired_ci_low: float | None = None  # Tango 95 % interval over the recorded pairs
    paired_ci_high: float | None = None
    k1: int | None = None  # counts behind the comparison (binary), for wording and MDE
    n1: int = 0
    k0: int | None = None
    n0: int = 0

    def to_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in COMPARISON_KEYS}
        d.update(
            prob_better=self.prob_better,
            prob_better_adjusted=False,
            paired_p=self.paired_p,
            paired_n=self.paired_n,
            paired_p_adjusted=self.paired_p_adjusted,
            paired_test="mcnemar-exact" if self.paired_p is not None else None,
            role=self.role,
            in_family=self.in_family,
            p_source=self.p_source,
            p_in_family=self.p_in_family,
            paired_ci_low=self.paired_ci_low,
            paired_ci_high=self.paired_ci_high,
        )
        return clean(d)


@dataclass(frozen=True)
class PooledRow:
    table: str
    policy: str
    baseline: str
    p_value: float | None
    test: str
    odds_ratio: float | None
    strata: int
    role: str = "primary"
    p_adjusted: float | None = None  # Holm across the table's pooled rows (several policies)
    diff: float | None = None  # pooled rate difference (descriptive: total k/n per arm)
    warning: str = ""  # why the pooled test may not be valid for the design
    p_source: str = "fixed-n"  # fixed-n | sequential (scope: primary stopped the campaign)
    paired: bool = False  # a stratified paired test over the recorded pairs
    pairs: int | None = None  # pairs behind a paired test
    diff_ci_low: float | None = None  # paired (Tango) or repeated (sequential) interval
    diff_ci_high: float | None = None

    def to_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in POOLED_KEYS}
        d.update(
            odds_ratio=self.odds_ratio,
            strata=self.strata,
            role=self.role,
            p_adjusted=self.p_adjusted,
            warning=self.warning or None,
            diff=self.diff,
            diff_ci_low=self.diff_ci_low,
            diff_ci_high=self.diff_ci_high,
            p_source=self.p_source,
            paired=self.paired,
            pairs=self.pairs,
        )
        return clean(d)
