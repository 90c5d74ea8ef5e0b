"""The pooled CMH's continuity correction with its guard (valid decisions, item 10): where
|sum(a - E[a])| >= 1/2 it is statsmodels' corrected test to the digit; below, the corrected
statistic is 0 (p = 1), never the square of a negative number."""

from __future__ import annotations

import random

import numpy as np
import pytest
from statsmodels.stats.contingency_tables import StratifiedTable

from evo0_eval.stats.binary import pooled_stratified


def _statsmodels(strata, correction: bool) -> tuple[float, float]:
    st = StratifiedTable(
        [np.array([[k1, n1 - k1], [k0, n0 - k0]], dtype=float) for k1, n1, k0, n0 in strata]
    )
    diff = float(np.sum(st.table[0, 0, :] - st._apb * st._apc / st._n))
    return float(st.test_null_odds(correction=correction).pvalue), diff


def test_the_audits_case_is_not_significant():
    res = pooled_stratified([(25, 26, 1, 1)])
    assert res.p_value == 1.0  # |sum| = 1/27 < 1/2: no evidence at all
    spurious, _ = _statsmodels([(25, 26, 1, 1)], correction=True)
    assert spurious < 0.05  # what statsmodels says without the guard


def test_equals_statsmodels_wherever_the_correction_is_valid():
    rng = random.Random(3)
    checked = 0
    for _ in range(300):
        strata = []
        for _ in range(rng.randint(1, 5)):
            n1, n0 = rng.randint(2, 20), rng.randint(2, 20)
            strata.append((rng.randint(0, n1), n1, rng.randint(0, n0), n0))
        if any(k1 + k0 in (0, n1 + n0) for k1, n1, k0, n0 in strata):
            continue  # strata without variation are dropped by pooled_stratified
        ref, diff = _statsmodels(strata, correction=True)
        ours = pooled_stratified(strata).p_value
        if abs(diff) >= 0.5:
            assert ours == pytest.approx(ref, rel=1e-9, abs=1e-12)
            checked += 1
        else:
            assert ours == 1.0
    assert checked > 100
