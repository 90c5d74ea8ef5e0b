"""Report data: the `Report` every renderer reads, its summary sentences and deviations, and
the JSON contract built from them.

A `Report` is plain data (no DB, no terminal), so JSON, CSV, Markdown, LaTeX, HTML and the
terminal all show the same numbers. Its rows live by meaning: the table layout in
`report.model_layout`, the analysis rows and their contract keys in `report.model_rows`,
the descriptive rows in `report.model_descriptive`, all-pairs and sweep rows in
`report.model_multi`, degradation in `report.model_degradation`.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

from evo0_eval.protocol.schema import CellKey
from evo0_eval.report.jsonable import clean
from evo0_eval.report.model_degradation import DegradationRow, InteractionRow
from evo0_eval.report.model_descriptive import AverageRow, Distribution, LatencyRow, TagRow
from evo0_eval.report.model_layout import TableInfo
from evo0_eval.report.model_multi import PairRow, RankingRow, SweepRow
from evo0_eval.report.model_rows import CellRow, ComparisonRow, PooledRow
from evo0_eval.store.reads.counts import Artifact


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
