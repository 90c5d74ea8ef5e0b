"""Repeated confidence intervals cover at the nominal level (issue 22, item 4).

Coverage at the stopping look is computed exactly, through the rule itself: the rule and the
interval depend on the pairs only through the counts of the four pair outcomes at each look,
so every combination of look-to-look counts is replayed once (one sequence in the right
counts) and weighted by its multinomial probability. The Wald interval with an SE floored at
1e-6 covered 0.650 at 0.0 vs 0.9 and printed "+1.000 to +1.000" for 0/10 vs 10/10.
"""

from __future__ import annotations

import functools
import itertools
import math

import pytest
from scipy.stats import multinomial

from evo0_eval.stats import sequential as sq

OUTCOMES = ((1, 1), (1, 0), (0, 1), (0, 0))  # (baseline, compared)


def _compositions(m: int) -> list[tuple[int, ...]]:
    return [c for c in itertools.product(range(m + 1), repeat=4) if sum(c) == m]


def _probs(pb: float, pc: float, rho: float) -> list[float]:
    both = pb * pc + rho * math.sqrt(pb * (1 - pb) * pc * (1 - pc))
    both = min(max(both, max(0.0, pb + pc - 1)), min(pb, pc))
    return [both, pb - both, pc - both, 1 - pb - pc + both]


def coverage_at_stop(pb: float, pc: float, rho: float, n_max: int, spending: str) -> float:
    """Exact P(the CI printed at the stopping look covers pc - pb), two looks (0.5, 1)."""
    q = _probs(pb, pc, rho)
    half = n_max // 2
    first = {c: float(multinomial.pmf(c, half, q)) for c in _compositions(half)}
    second = {c: float(multinomial.pmf(c, n_max - half, q)) for c in _compositions(n_max - half)}
    theta, covered = pc - pb, 0.0
    for c1, w1 in first.items():
        if w1 == 0:
            continue
        for c2, w2 in second.items():
            if w2 == 0:
                continue
            low, high = _printed_ci(c1, c2, n_max, spending)
            if low - 1e-12 <= theta <= high + 1e-12:
                covered += w1 * w2
    return covered


@functools.cache
def _printed_ci(
    c1: tuple[int, ...], c2: tuple[int, ...], n_max: int, spending: str
) -> tuple[float, float]:
    """The interval the rule prints for one sequence with these look-to-look counts."""
    seq = [o for o, k in zip(OUTCOMES, c1) for _ in range(k)]
    seq += [o for o, k in zip(OUTCOMES, c2) for _ in range(k)]
    look = sq.run_group_sequential(seq, n_max, 0.05, (0.5, 1.0), spending)
    assert look.ci is not None
    return look.ci


@pytest.mark.parametrize(
    ("pb", "pc", "rho"),
    [(0.0, 0.9, 0.0), (0.1, 0.9, 0.0), (0.3, 0.3, 0.0), (0.5, 0.5, -1.0), (0.05, 0.95, 0.0)],
)
def test_coverage_at_the_stopping_look_is_nominal(pb: float, pc: float, rho: float) -> None:
    assert coverage_at_stop(pb, pc, rho, 10, "obrien-fleming") >= 0.95


def test_simultaneous_coverage_bounds_the_coverage_at_any_stop() -> None:
    """The enumerated simultaneous coverage is at most the coverage at the rule's stop, and
    holds the nominal level at n_max 20 for both spendings."""
    from evo0_eval.stats.repeated_ci import simultaneous_coverage

    at = sq.look_pairs((0.5, 1.0), 10)
    zs = sq.gs_boundaries((0.5, 1.0), 0.05, "obrien-fleming")
    sim = simultaneous_coverage(0.1, 0.9, 0.0, at, zs)
    assert sim <= coverage_at_stop(0.1, 0.9, 0.0, 10, "obrien-fleming") + 1e-12
    for spending in ("obrien-fleming", "pocock"):
        zs = sq.gs_boundaries((0.5, 1.0), 0.05, spending)
        for pb, pc, rho in [(0.0, 0.95, 0.0), (0.5, 0.5, -1.0), (0.3, 0.5, -1.0)]:
            assert simultaneous_coverage(pb, pc, rho, (10, 20), zs) >= 0.95


def test_no_zero_width_interval_unless_the_data_force_one() -> None:
    """0/10 vs 10/10: the interval reaches +1 but is not the point +1."""
    look = sq.run_group_sequential([(0, 1)] * 10, 10, 0.05, (0.5, 1.0), "obrien-fleming")
    assert look.ci is not None
    low, high = look.ci
    assert high == pytest.approx(1.0) and 0.0 < low < 0.9
    tied = sq.run_group_sequential([(1, 1)] * 10, 10, 0.05, (0.5, 1.0), "obrien-fleming")
    assert tied.ci is not None and tied.ci[0] < 0 < tied.ci[1]
