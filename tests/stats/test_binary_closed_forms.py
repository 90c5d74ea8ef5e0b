"""The closed forms `stats.binary` computes without statsmodels (so a report never imports
statsmodels and pandas): Wilson, Newcombe's hybrid score interval, exact McNemar and the
Mantel-Haenszel pooled odds ratio, each equal to statsmodels' own value over every table of
a grid (statsmodels stays the reference the values are checked against)."""

from __future__ import annotations

import itertools
import math
import warnings

import numpy as np
import pytest
from statsmodels.stats.contingency_tables import StratifiedTable, mcnemar
from statsmodels.stats.proportion import confint_proportions_2indep, proportion_confint

from evo0_eval import stats
from evo0_eval.stats import binary

SIZES = (1, 2, 5, 9, 20)


@pytest.mark.parametrize("alpha", [0.05, 0.1])
def test_wilson_equals_statsmodels_on_every_count(alpha):
    for n in (*SIZES, 57):
        for k in range(n + 1):
            low, high = proportion_confint(k, n, alpha=alpha, method="wilson")
            rate = k / n
            want = (min(max(low, 0.0), rate), max(min(high, 1.0), rate))
            assert stats.wilson(k, n, alpha) == pytest.approx(want, abs=1e-12), (k, n)


@pytest.mark.parametrize("alpha", [0.05, 0.2])
def test_newcombe_equals_statsmodels_on_every_table(alpha):
    for n1, n0 in itertools.product(SIZES, SIZES):
        for k1, k0 in itertools.product(range(n1 + 1), range(n0 + 1)):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", RuntimeWarning)
                want = confint_proportions_2indep(
                    k1, n1, k0, n0, method="newcomb", compare="diff", alpha=alpha
                )
            got = binary.newcombe_diff_ci(k1, n1, k0, n0, alpha)
            assert got == pytest.approx(tuple(map(float, want)), abs=1e-12), (k1, n1, k0, n0)
    assert all(math.isnan(x) for x in binary.newcombe_diff_ci(0, 0, 1, 2))


def test_exact_mcnemar_equals_statsmodels_on_every_split():
    for n in range(binary.MIN_N, 16):
        for both, only1, only0 in itertools.product(range(n + 1), repeat=3):
            neither = n - both - only1 - only0
            if neither < 0:
                continue
            pairs = (
                [(True, True)] * both
                + [(True, False)] * only1
                + [(False, True)] * only0
                + [(False, False)] * neither
            )
            want = mcnemar([[both, only1], [only0, neither]], exact=True).pvalue
            assert binary.mcnemar_exact(pairs) == pytest.approx(float(want), abs=1e-14)


def test_pooled_odds_ratio_equals_statsmodels():
    rng = np.random.default_rng(3)
    for _ in range(300):
        strata = []
        for _ in range(int(rng.integers(1, 5))):
            n1, n0 = (int(x) for x in rng.integers(2, 25, size=2))
            strata.append((int(rng.integers(0, n1 + 1)), n1, int(rng.integers(0, n0 + 1)), n0))
        res = stats.pooled_stratified(strata)
        used = [s for s in strata if 0 < s[0] + s[2] < s[1] + s[3]]
        if not used:
            assert res.odds_ratio is None and res.p_value is None
            continue
        tables = [np.array([[k1, n1 - k1], [k0, n0 - k0]], float) for k1, n1, k0, n0 in used]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            want = float(StratifiedTable(tables).oddsratio_pooled)
        if math.isfinite(want):
            assert res.odds_ratio == pytest.approx(want, rel=1e-12), strata
        else:
            assert res.odds_ratio is None, strata
