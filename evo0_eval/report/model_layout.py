"""A report table's layout: which cells of the protocol it shows (`Column`) and how the
table is set up (`TableInfo`: its policies and baseline, its Holm family and why, its trial
counts). The analysis reads the layout to know what to compute; renderers read it to know
where each number goes, so one layout serves both.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from evo0_eval.protocol.schema import CellKey
from evo0_eval.scores import kind_class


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
