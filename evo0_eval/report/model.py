"""Report data: the tidy rows every renderer reads, and the JSON contract built from them.

A `Report` is plain data (no DB, no terminal), so JSON, CSV, Markdown, LaTeX, HTML and the
terminal all show the same numbers. Contract keys (other tools read them) are listed in the
`*_KEYS` tuples; extra keys (`k`, `label`, `note`, ...) follow them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from evo0_eval.protocol.schema import CellKey
from evo0_eval.report.jsonable import clean
from evo0_eval.report.model_degradation import DegradationRow, InteractionRow
from evo0_eval.report.model_multi import PairRow, RankingRow, SweepRow
from evo0_eval.scores import kind_class
from evo0_eval.store.reads.counts import Artifact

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
TAG_KEYS = ("table", "policy", "tag", "count", "failed", "n")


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


@dataclass(frozen=True)
class SummaryLine:
    """One sentence of the report's summary (`report.wording` writes them)."""

    table: str
    scope: str  # "primary", "secondary: <cell>", "omnibus" or "across tables"
    verdict: str  # better | worse | not_resolved | insufficient
    text: str

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class Deviation:
    """One departure from the plan (invalid trial, amendment, incomplete cell, ...)."""

    table: str
    kind: str
    text: str
    count: int = 1
    trial: int | None = None

    def to_dict(self) -> dict[str, Any]:
        return clean(asdict(self))


@dataclass(frozen=True)
class AverageRow:
    """The paper-style Average: a mean of per-task rates (rings as a fraction of max).
    Descriptive only: it mixes scales, so it is never tested."""

    table: str
    policy: str
    value: float | None
    tasks: int
    trials: int

    def to_dict(self) -> dict[str, Any]:
        return clean({**asdict(self), "descriptive": True})


@dataclass(frozen=True)
class Column:
    """One cell of the protocol as a table shows it (a task column or a condition row)."""

    task: str
    condition: str | None
    level: str | None
    kind: str  # binary | rings | stages
    metrics: tuple[str, ...]
    trials: int  # declared per policy
    task_title: str
    condition_title: str = ""
    level_title: str = ""
    magnitude: float | None = None
    unit: str | None = None
    max_score: int | None = None

    @property
    def key(self) -> CellKey:
        return CellKey(self.task, self.condition, self.level)

    @property
    def ordinal(self) -> bool:
        """A mean score (rings), not a success rate: no pooled test, rate plot or drop test."""
        return kind_class(self.kind).ordinal

    @property
    def per_stage(self) -> bool:
        """One success metric per stage (stage counts are needed, the table shows overall)."""
        return kind_class(self.kind).per_stage

    @property
    def primary_metric(self) -> str:
        """The metric compared across policies: success, score, or the last (overall) stage."""
        return self.metrics[-1]


@dataclass(frozen=True)
class TableInfo:
    name: str
    kind: str  # "tasks" (Table I layout) or "conditions" (Table II layout)
    title: str
    protocol: str
    campaign_id: int | None
    baseline: str
    policies: tuple[str, ...]
    labels: dict[str, str]
    columns: tuple[Column, ...]
    base_condition: str | None = None
    holm_family: tuple[str, ...] = ()
    family_why: str = ""
    # (comparison id, the p it entered Holm with, that p's source) for every member
    family_members: tuple[tuple[str, float | None, str], ...] = ()
    exploratory_baseline: str | None = None  # `report --baseline`: an extra, labelled view
    analysis: dict[str, Any] = field(default_factory=dict)
    invalid: int = 0
    pending: int = 0
    done: int = 0

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "kind": self.kind,
            "title": self.title,
            "protocol": self.protocol,
            "campaign_id": self.campaign_id,
            "baseline": self.baseline,
            "policies": list(self.policies),
            "labels": dict(self.labels),
            "base_condition": self.base_condition,
            "adjustment": {
                "method": "holm",
                "family": list(self.holm_family),
                "why": self.family_why,
                "members": [
                    {"comparison": c, "p": p, "p_source": src} for c, p, src in self.family_members
                ],
            },
            "exploratory_baseline": self.exploratory_baseline,
            "analysis": dict(self.analysis),
            "trials": {"done": self.done, "invalid": self.invalid, "pending": self.pending},
        }


@dataclass(frozen=True)
class Distribution:
    """Ring-score histogram of one cell and policy (for plots)."""

    table: str
    task: str
    condition: str | None
    level: str | None
    policy: str
    counts: tuple[tuple[int, int], ...]  # (score, trials)
    max_score: int


@dataclass(frozen=True)
class TagRow:
    """How many of a policy's failed trials carry one failure tag: what went wrong, not
    only how often (the sim scene's checks or the operator name it)."""

    table: str
    policy: str
    label: str
    tag: str
    count: int  # failed trials with the tag
    failed: int  # failed trials of the policy in the table
    n: int  # scored trials of the policy in the table

    @property
    def share(self) -> float | None:
        """The share of failed trials the tag explains (tags may overlap, shares may sum
        above 1)."""
        return self.count / self.failed if self.failed else None

    def to_dict(self) -> dict[str, Any]:
        d = {k: getattr(self, k) for k in TAG_KEYS}
        d.update(label=self.label, share=self.share)
        return clean(d)


@dataclass(frozen=True)
class LatencyRow:
    """Per-call policy latency over a campaign (remote and torch policies record it)."""

    table: str
    policy: str
    label: str
    calls: int
    p50_ms: float
    p95_ms: float

    def to_dict(self) -> dict[str, Any]:
        return clean(asdict(self))


@dataclass
class Report:
    tables: list[TableInfo] = field(default_factory=list)
    cells: list[CellRow] = field(default_factory=list)
    comparisons: list[ComparisonRow] = field(default_factory=list)
    pooled: list[PooledRow] = field(default_factory=list)
    averages: list[AverageRow] = field(default_factory=list)
    distributions: list[Distribution] = field(default_factory=list)
    provenance: dict[str, Any] = field(default_factory=dict)
    protocols: list[dict[str, Any]] = field(default_factory=list)  # summaries for HTML
    artifacts: list[Artifact] = field(default_factory=list)  # trial videos
    latency: list[LatencyRow] = field(default_factory=list)
    durations: list[Any] = field(default_factory=list)  # report.durations.DurationRow
    tags: list[TagRow] = field(default_factory=list)  # failure-tag breakdown
    notes: list[str] = field(default_factory=list)
    ranking: list[RankingRow] = field(default_factory=list)  # all-pairs protocols only
    pairwise: list[PairRow] = field(default_factory=list)
    sweeps: list[SweepRow] = field(default_factory=list)  # protocols with `sweeps:`
    summary: list[SummaryLine] = field(default_factory=list)
    deviations: list[Deviation] = field(default_factory=list)
    omnibus: list[dict[str, Any]] = field(default_factory=list)  # Cochran's Q per cell
    degradation: list[DegradationRow] = field(default_factory=list)  # drops from base
    interaction: list[InteractionRow] = field(default_factory=list)  # degrades less?
    sim_assisted: list[Any] = field(default_factory=list)  # report --sim-twin (PPI++)
    safety: list[Any] = field(default_factory=list)  # report.safety.SafetyRow
    agreement: list[Any] = field(default_factory=list)  # rater agreement (report.agreement)
    disagreements: list[Any] = field(default_factory=list)  # by trial (report.agreement)

    @property
    def empty(self) -> bool:
        return not any(c.n for c in self.cells)

    def cells_of(self, table: str) -> list[CellRow]:
        return [c for c in self.cells if c.table == table]

    def comparisons_of(self, table: str) -> list[ComparisonRow]:
        return [c for c in self.comparisons if c.table == table]

    def index(self) -> dict[tuple, CellRow]:
        """Cells by (table, (task, condition, level), policy, metric)."""
        return {(c.table, CellKey.of(c), c.policy, c.metric): c for c in self.cells}

    def to_dict(self) -> dict[str, Any]:
        return {
            "summary": [s.to_dict() for s in self.summary],
            "cells": [c.to_dict() for c in self.cells],
            "comparisons": [c.to_dict() for c in self.comparisons],
            "pooled": [p.to_dict() for p in self.pooled],
            "provenance": clean(self.provenance),
            "descriptive": [a.to_dict() for a in self.averages],
            "tables": [t.to_dict() for t in self.tables],
            "latency": [r.to_dict() for r in self.latency],
            "durations": [r.to_dict() for r in self.durations],
            "tags": [r.to_dict() for r in self.tags],
            "deviations": [d.to_dict() for d in self.deviations],
            "omnibus": clean(self.omnibus),
            "empty": self.empty,
            "notes": list(self.notes),
            "ranking": [r.to_dict() for r in self.ranking],
            "pairwise": [r.to_dict() for r in self.pairwise],
            "sweeps": [r.to_dict() for r in self.sweeps],
            "degradation": [r.to_dict() for r in self.degradation],
            "interaction": [r.to_dict() for r in self.interaction],
            "sim_assisted": [r.to_dict() for r in self.sim_assisted],
            "safety": [r.to_dict() for r in self.safety],
            "agreement": [r.to_dict() for r in self.agreement],
            "disagreements": [r.to_dict() for r in self.disagreements],
        }
