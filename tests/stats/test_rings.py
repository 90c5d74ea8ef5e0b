"""Ring-score statistics (`report.stats.rings`): Brunner-Munzel, bootstrap intervals and the
degenerate samples where they are undefined."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps

from evo0_eval.stats.rings import compare_rings, ring_mean_ci

RINGS_1 = [5, 4, 3, 5, 5, 4, 3, 2, 5, 4, 0, 1, 3, 3, 4]
RINGS_0 = [3, 2, 3, 5, 4, 0, 0, 1, 3, 4, 4, 5, 2, 3, 0]


def test_ring_mean_ci():
    mean, low, high = ring_mean_ci(RINGS_1, rng=np.random.default_rng(1))
    assert mean == pytest.approx(np.mean(RINGS_1)) and low < mean < high
    assert low >= 0 and high <= 5
    again = ring_mean_ci(RINGS_1, rng=np.random.default_rng(1))
    assert again == (mean, low, high)  # the seeded generator makes it reproducible
    const = ring_mean_ci([3] * 15, rng=np.random.default_rng(1))  # no zero-width interval
    assert const[0] == 3.0 and math.isnan(const[1]) and math.isnan(const[2])
    assert all(math.isnan(v) for v in ring_mean_ci([], rng=np.random.default_rng(1)))
    single = ring_mean_ci([4], rng=np.random.default_rng(1))
    assert single[0] == 4.0 and math.isnan(single[1])


def test_compare_rings_brunner_munzel():
    res = compare_rings(RINGS_1, RINGS_0, rng=np.random.default_rng(2))
    direct = sps.brunnermunzel(RINGS_1, RINGS_0, alternative="two-sided", distribution="t")
    assert res.p_value == pytest.approx(direct.pvalue)
    assert res.test == "brunner-munzel two-sided (t approximation)"
    assert res.diff == pytest.approx(np.mean(RINGS_1) - np.mean(RINGS_0))
    assert res.diff_ci_low < res.diff < res.diff_ci_high


def test_compare_rings_degenerate():
    rng = np.random.default_rng(3)
    equal = compare_rings([3] * 15, [3] * 15, rng=rng)
    assert equal.p_value == 1.0 and "all scores equal" in equal.test
    assert equal.diff == 0.0  # two constant samples: no zero-width interval
    assert math.isnan(equal.diff_ci_low) and math.isnan(equal.diff_ci_high)
    small = compare_rings([5] * 5, [0] * 5, rng=rng)  # 252 partitions: exact
    assert small.p_value == pytest.approx(2 / math.comb(10, 5))
    assert "permutation" in small.test and "exact" in small.test
    big = compare_rings([5] * 15, [0] * 15, rng=rng)
    assert "monte carlo" in big.test and 0 < big.p_value < 1e-3
    few = compare_rings([5, 4], [0, 1, 2], rng=rng)
    assert few.p_value is None and few.test == "insufficient trials (n<5)"
