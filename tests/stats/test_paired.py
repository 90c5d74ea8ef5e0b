import math

import numpy as np
import pytest
from scipy.stats import binomtest, multinomial, norm

from evo0_eval.stats import paired as pd

Z = float(norm.isf(0.025))


def test_tango_published_example():
    """Bentur et al. (2009) in Fagerland, Lydersen & Laake (2014), ch. 8: n12 = 1, n21 = 7,
    N = 21; Tango asymptotic score CI -0.2857 (-0.5172 to -0.0260)."""
    lo, hi = pd.tango_interval(1, 7, 21)
    assert (lo, hi) == (pytest.approx(-0.5172, abs=5e-5), pytest.approx(-0.0260, abs=5e-5))
    assert pd.compare_paired(1, 7, 21).diff == pytest.approx(-6 / 21)


@pytest.mark.parametrize("n", [5, 20, 100])
def test_tango_without_discordant_pairs_is_closed_form(n):
    lo, hi = pd.tango_interval(0, 0, n)
    assert hi == pytest.approx(Z * Z / (n + Z * Z), abs=1e-9) and lo == pytest.approx(-hi)


def _brute_tango(b, c, n, step=1e-4):
    """Invert the score test on a grid, the constrained MLE found numerically (no closed form)."""
    from scipy.optimize import minimize_scalar

    inside = []
    for d in np.arange(-1 + step, 1, step):
        lo, hi = max(0.0, -d), (1 - d) / 2

        def nll(q, d=d):  # d bound now: the function is used within this iteration only
            return -(
                b * math.log(max(q + d, 1e-300))
                + c * math.log(max(q, 1e-300))
                + (n - b - c) * math.log(max(1 - 2 * q - d, 1e-300))
            )

        q = (
            minimize_scalar(nll, bounds=(lo, hi), method="bounded", options={"xatol": 1e-12}).x
            if hi > lo
            else lo
        )
        var = n * (2 * q + d * (1 - d))
        z = (b - c - n * d) / math.sqrt(var) if var > 0 else math.inf
        if abs(z) <= Z:
            inside.append(d)
    return min(inside), max(inside)


@pytest.mark.parametrize("b,c,n", [(8, 1, 15), (3, 3, 10), (0, 4, 12), (10, 0, 10), (5, 2, 40)])
def test_tango_equals_grid_inversion(b, c, n):
    lo, hi = pd.tango_interval(b, c, n)
    blo, bhi = _brute_tango(b, c, n, step=1e-3)
    assert lo == pytest.approx(blo, abs=1.5e-3) and hi == pytest.approx(bhi, abs=1.5e-3)


@pytest.mark.parametrize("b,c", [(0, 0), (5, 0), (10, 2), (3, 7), (8, 1), (20, 20)])
def test_mcnemar_equals_statsmodels_and_the_report(b, c):
    from statsmodels.stats.contingency_tables import mcnemar

    from evo0_eval.stats import mcnemar_exact

    ref = mcnemar([[4, b], [c, 4]], exact=True).pvalue
    assert pd.mcnemar_p(b, c) == pytest.approx(ref, abs=1e-12)
    pairs = [(True, True)] * 4 + [(True, False)] * b + [(False, True)] * c + [(False, False)] * 4
    assert pd.mcnemar_p(b, c) == pytest.approx(mcnemar_exact(pairs), abs=1e-12)


def test_small_samples_get_no_p_value():
    assert pd.compare_paired(3, 0, 4).p_value is None
    with pytest.raises(ValueError):
        pd.compare_paired(8, 9, 15)


def test_critical_values_equal_binomtest_everywhere():
    crit = pd.mcnemar_critical(60, 0.05)
    for m in range(1, 61):
        for b in range(m + 1):
            reject = binomtest(b, m, 0.5).pvalue <= 0.05
            assert reject == (b >= crit[m] or b <= m - crit[m]), (m, b)


def _brute_paired_power(p1, p2, r, n):
    pb, pc = (r + p1 - p2) / 2, (r - p1 + p2) / 2
    total = 0.0
    for b in range(n + 1):
        for c in range(n + 1 - b):
            if b + c and binomtest(b, b + c, 0.5).pvalue <= 0.05:
                total += multinomial.pmf([b, c, n - b - c], n, [pb, pc, 1 - pb - pc])
    return total


@pytest.mark.parametrize(
    "p1,p2,r,n", [(0.6, 0.3, 0.4, 12), (0.5, 0.5, 0.3, 10), (0.9, 0.3, 0.7, 8)]
)
def test_paired_power_equals_enumeration(p1, p2, r, n):
    assert pd.paired_power(p1, p2, r, n) == pytest.approx(
        _brute_paired_power(p1, p2, r, n), abs=1e-10
    )


def test_paired_power_matches_simulation():
    p1, p2, r, n = 0.6, 0.3, 0.4, 30
    pb, pc = (r + p1 - p2) / 2, (r - p1 + p2) / 2
    draws = np.random.default_rng(5).multinomial(n, [pb, pc, 1 - pb - pc], 20_000)
    cache: dict = {}
    hits = 0
    for b, c, _ in draws:
        key = (int(b), int(c))
        if key not in cache:
            cache[key] = b + c > 0 and binomtest(key[0], key[0] + key[1], 0.5).pvalue <= 0.05
        hits += cache[key]
    exact = pd.paired_power(p1, p2, r, n)
    assert abs(hits / 20_000 - exact) < 4 * math.sqrt(exact * (1 - exact) / 20_000)


def test_pairs_needed_is_the_first_n_reaching_the_target():
    res = pd.pairs_needed(0.6, 0.3, 0.4, 0.8)
    assert res.power_achieved >= 0.8
    assert res.power_achieved == pytest.approx(pd.paired_power(0.6, 0.3, 0.4, res.n))
    assert all(pd.paired_power(0.6, 0.3, 0.4, n) < 0.8 for n in range(2, res.n))


def test_impossible_discordant_rate():
    with pytest.raises(ValueError, match="impossible"):
        pd.pairs_needed(0.3, 0.9, 0.1, 0.8)  # |p1 - p2| = 0.6 pairs must at least disagree
    with pytest.raises(ValueError, match="impossible"):
        pd.pairs_needed(0.9, 0.8, 0.5, 0.8)  # only 0.3 of pairs can fail at all
