"""Report rows for three or more policies and for parameter sweeps (JSON keys `ranking`,
`pairwise`, `sweeps`): plain data, like the rest of `report.model`."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

from evo0_eval.report.jsonable import clean

RANKING_KEYS = ("table", "policy", "strength", "ci_low", "ci_high", "letters")


@dataclass(frozen=True)
class RankingRow:
    """Bradley-Terry-Davidson log-strength (mean 0 over the table's policies) with its
    percentile bootstrap interval over initial conditions, and the compact letters."""

    table: str
    policy: str
    strength: float
    ci_low: float
    ci_high: float
    letters: str
    label: str
    rank: int
    blocks: int
    at_bound: bool

    def to_dict(self) -> dict[str, Any]:
        return clean(asdict(self))


@dataclass(frozen=True)
class PairRow:
    """One pair over the shared initial conditions: wins, losses, ties, exact McNemar p and
    its Holm adjustment over every pair of the table."""

    table: str
    policy_a: str
    policy_b: str
    wins_a: int
    wins_b: int
    ties: int
    p_value: float
    p_adjusted: float
    test: str = "mcnemar-exact two-sided over shared initial conditions"

    def to_dict(self) -> dict[str, Any]:
        return clean(asdict(self))


@dataclass(frozen=True)
class SweepPoint:
    policy: str
    value: Any
    label: str
    k: int
    n: int
    rate: float | None
    ci_low: float | None
    ci_high: float | None


@dataclass(frozen=True)
class SweepRow:
    """Success against a swept parameter in one cell: a linear-by-linear (Mantel's N-1 form of Cochran-Armitage)
    trend test and the largest drop from the best value (exact max-type permutation p; the
    field keeps its name `drop_p_holm`)."""

    table: str
    task: str
    condition: str | None
    level: str | None
    policy: str
    parameter: str
    points: tuple[SweepPoint, ...]
    trend_z: float | None
    trend_p: float | None
    trend_test: str
    best: str | None
    largest_drop: float | None
    drop_at: str | None
    drop_p_holm: float | None
    drop_test: str

    def to_dict(self) -> dict[str, Any]:
        return clean(asdict(self))
