"""Descriptive rows of a report, never tested: the paper-style Average, ring-score
distributions, failure-tag counts and per-call policy latency. Kept apart from the analysis
rows (`report.model_rows`) because no p-value or verdict is read from them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from evo0_eval.report.jsonable import clean

TAG_KEYS = ("table", "policy", "tag", "count", "failed", "n")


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
