"""Rate intervals and independent-arm comparisons: thin views over the report's statistics.

Every decide module takes the report's functions from HERE, so the report's statistics can
move without touching more than this one import.
"""

from __future__ import annotations

from dataclasses import dataclass

from evo0_eval.report.stats import (  # the one import of the report's statistics
    ASYMPTOTIC_TEST,
    EXACT_MAX_N,
    EXACT_TEST,
    MIN_N,
    Comparison,
    compare_binary,
    insufficient,
    wilson,
)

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
