"""Rate intervals and independent-arm comparisons for planning: thin views over `binary`
and `common`, so the planning modules (`paired`, `power`, `planning`) read the comparisons
the report runs from one place.
"""

from __future__ import annotations

from dataclasses import dataclass

from evo0_eval.stats.binary import (
    ASYMPTOTIC_TEST,
    EXACT_MAX_N,
    EXACT_TEST,
    compare_binary,
    wilson,
)
from evo0_eval.stats.common import MIN_N, Comparison, insufficient

__all__ = [
    "ASYMPTOTIC_TEST",
    "EXACT_MAX_N",
    "EXACT_TEST",
    "MIN_N",
    "Comparison",
    "RateInterval",
    "compare_binary",
    "insufficient",
    "rate_interval",
    "wilson",
]

WILSON = "wilson score interval"


@dataclass(frozen=True)
class RateInterval:
    k: int
    n: int
    rate: float
    ci_low: float
    ci_high: float
    method: str


def rate_interval(k: int, n: int, alpha: float = 0.05) -> RateInterval:
    """k/n with the Wilson interval the report prints for every binary cell."""
    if n < 1 or not 0 <= k <= n:
        raise ValueError(f"need 0 <= k <= n and n >= 1, got {k}/{n}")
    low, high = wilson(k, n, alpha)
    return RateInterval(k, n, k / n, low, high, WILSON)
