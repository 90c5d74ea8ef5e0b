"""Binary statistics (`report.stats.binary`): values equal scipy/statsmodels and independent
checks on the paper's counts."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats as sps
from scipy.special import betaln
from statsmodels.stats.contingency_tables import StratifiedTable
from statsmodels.stats.multitest import multipletests
from statsmodels.stats.proportion import proportion_confint

from evo0_eval import stats
from evo0_eval.stats import (
    ASYMPTOTIC_TEST,
    EXACT_MAX_N,
    EXACT_TEST,
    compare_binary,
    consistency,
    holm,
    mcnemar_exact,
    one_sided_drop,
    pooled_stratified,
    posterior_prob_better,
    wilson,
)

# Table I binary tasks as (k_evo0, n, k_pi0, n): peg-in-hole, middle bottle, can, transparent.
PAPER_BINARY = [(10, 15, 3, 15), (4, 15, 2, 15), (6, 10, 2, 10), (13, 20, 6, 20)]
PEG_P = 0.012673  # two-sided Boschloo, arms as independent binomials (scipy 1.17)


def _brute_boschloo(k1: int, n1: int, k0: int, n0: int) -> float:
    """Independent check: sup over the common rate of P(Fisher p <= observed), fine grid."""
    fisher = np.array(
        [
            [sps.fisher_exact([[a, n1 - a], [c, n0 - c]]).pvalue for c in range(n0 + 1)]
            for a in range(n1 + 1)
        ]
    )
    extreme = fisher <= fisher[k1, k0] * (1 + 1e-7)
    grid = np.linspace(1e-6, 1 - 1e-6, 4001)
    pa = sps.binom.pmf(np.arange(n1 + 1)[:, None], n1, grid)
    pc = sps.binom.pmf(np.arange(n0 + 1)[:, None], n0, grid)
    return float(np.einsum("ag,cg,ac->g", pa, pc, extreme).max())


def test_peg_in_hole_boschloo_matches_scipy_and_brute_force():
    res = compare_binary(10, 15, 3, 15)
    assert res.test == EXACT_TEST
    assert res.p_value == pytest.approx(PEG_P, abs=1e-4)
    assert res.p_value == pytest.approx(_brute_boschloo(10, 15, 3, 15), abs=2e-5)
    assert res.diff == pytest.approx(7 / 15)
    # Newcombe hybrid-score interval, values from statsmodels 0.15
    assert (res.diff_ci_low, res.diff_ci_high) == pytest.approx((0.112130, 0.689701), abs=1e-5)


def test_boschloo_orientation_is_arms_as_columns():
    """A row-per-arm table conditions on the success total and gives 0.01186 instead: the
    issue's "adjusted 0.047" came from that table. The arms are the fixed-size samples."""
    wrong = sps.boschloo_exact([[10, 5], [3, 12]]).pvalue
    assert wrong == pytest.approx(0.011863, abs=1e-5)
    assert abs(compare_binary(10, 15, 3, 15).p_value - wrong) > 5e-4
    assert compare_binary(3, 15, 10, 15).p_value == pytest.approx(PEG_P, abs=1e-6)  # symmetric


@pytest.mark.slow
def test_holm_over_the_paper_families():
    ps = [compare_binary(*c).p_value for c in PAPER_BINARY]
    assert ps == pytest.approx([PEG_P, 0.421339, 0.089409, 0.038483], abs=1e-5)
    adjusted = holm(ps)
    assert adjusted == pytest.approx(list(multipletests(ps, method="holm")[1]))
    # peg is the smallest of four: 4 x 0.012673 = 0.0507, just above 0.05
    assert adjusted[0] == pytest.approx(4 * PEG_P, abs=1e-4)
    # with the ring task's p in the family (any p above peg's) it becomes 5 x p
    five = holm([*ps, 0.33])
    assert five[0] == pytest.approx(5 * PEG_P, abs=1e-4)


def test_pooled_real_world_tasks_clearly_significant():
    assert sum(c[0] for c in PAPER_BINARY) == 33 and sum(c[2] for c in PAPER_BINARY) == 13
    res = pooled_stratified(PAPER_BINARY)
    direct = StratifiedTable(
        [np.array([[k1, n1 - k1], [k0, n0 - k0]]) for k1, n1, k0, n0 in PAPER_BINARY]
    )
    assert res.p_value == pytest.approx(direct.test_null_odds(correction=True).pvalue)
    assert res.p_value < 1e-3
    assert res.odds_ratio == pytest.approx(direct.oddsratio_pooled)
    assert "4 of 4 strata" in res.test and "mantel-haenszel" in res.test


def test_pooled_degenerate_strata():
    base = pooled_stratified(PAPER_BINARY)
    # no-variation and empty-arm strata carry no information: dropped, same p, named
    padded = pooled_stratified([*PAPER_BINARY, (0, 10, 0, 10), (10, 10, 10, 10), (3, 5, 0, 0)])
    assert padded.p_value == pytest.approx(base.p_value)
    assert "4 of 7 strata" in padded.test
    # statsmodels alone returns p = 0.0 for an all-zero table; we refuse to test
    all_zero = pooled_stratified([(0, 10, 0, 10), (0, 15, 0, 15)])
    assert all_zero.p_value is None and "no informative strata" in all_zero.test
    assert pooled_stratified([]).p_value is None
    separated = pooled_stratified([(10, 10, 0, 10)])
    assert separated.p_value < 1e-3 and separated.odds_ratio is None  # infinite odds ratio


def test_wilson_matches_statsmodels_and_edges():
    assert wilson(3, 15) == pytest.approx(proportion_confint(3, 15, method="wilson"))
    assert all(math.isnan(v) for v in wilson(0, 0))
    low, high = wilson(0, 10)
    assert low == 0.0 and 0 < high < 0.3
    low, high = wilson(10, 10)
    assert high == 1.0 and 0.7 < low < 1
    with pytest.raises(ValueError):
        wilson(11, 10)


def test_wilson_coverage_simulation():
    """Average 95% coverage over a grid of p and n is close to nominal (seeded, vectorised)."""
    rng = np.random.default_rng(20250705)
    ps = np.linspace(0.05, 0.95, 19)
    ns = np.array([10, 15, 20, 30, 50, 100])
    p_grid, n_grid = np.meshgrid(ps, ns)
    reps = 2000
    k = rng.binomial(n_grid[..., None], p_grid[..., None], size=(*p_grid.shape, reps))
    low, high = proportion_confint(k, n_grid[..., None], alpha=0.05, method="wilson")
    covered = (low <= p_grid[..., None]) & (p_grid[..., None] <= high)
    coverage = covered.mean()
    assert 0.93 <= coverage <= 0.97
    # our wrapper returns the same interval as the vectorised call
    assert wilson(int(k[0, 0, 0]), 10) == pytest.approx((low[0, 0, 0], high[0, 0, 0]))


def _closed_form_better(k1: int, n1: int, k0: int, n0: int) -> float:
    """Exact P(theta1 > theta0) for integer Beta parameters (sum over a1 terms), as a check."""
    a1, b1, a0, b0 = 1 + k1, 1 + n1 - k1, 1 + k0, 1 + n0 - k0
    i = np.arange(a1)
    terms = betaln(a0 + i, b0 + b1) - np.log(b1 + i) - betaln(1 + i, b1) - betaln(a0, b0)
    return float(np.exp(terms).sum())  # Evan Miller's formula for P(theta1 > theta0)


def _quadrature_better(k1: int, n1: int, k0: int, n0: int) -> float:
    """P(theta1 > theta0) as the integral of pdf1 * cdf0 (adaptive quadrature): the
    reference the library's finite sums are checked against."""
    from scipy import integrate
    from scipy.stats import beta

    a1, b1, a0, b0 = 1 + k1, 1 + n1 - k1, 1 + k0, 1 + n0 - k0
    lo, hi = float(beta.ppf(1e-15, a1, b1)), float(beta.isf(1e-15, a1, b1))
    points = sorted({min(max(m, lo), hi) for m in (a1 / (a1 + b1), a0 / (a0 + b0))})
    value, _ = integrate.quad(
        lambda x: float(beta.pdf(x, a1, b1) * beta.cdf(x, a0, b0)),
        lo,
        hi,
        points=points,
        epsabs=1e-12,
        epsrel=1e-10,
        limit=400,
    )
    return value


@pytest.mark.parametrize(
    "counts",
    [
        (10, 15, 3, 15),
        (2, 15, 4, 15),
        (0, 5, 5, 5),
        (500, 1000, 520, 1000),
        (33, 60, 13, 60),
        (9990, 10000, 9975, 10000),
        (3, 10000, 9, 10000),
        (5000, 10000, 4900, 10000),
        (14, 15, 0, 15),
        (0, 15, 15, 15),
        (7, 8, 4000, 9000),
    ],
)
def test_posterior_exact(counts):
    got = posterior_prob_better(*counts)
    assert got == pytest.approx(_quadrature_better(*counts), abs=1e-8)
    if counts[0] < 2000:  # the one-sum closed form, in its own (longest) orientation
        assert got == pytest.approx(_closed_form_better(*counts), abs=1e-9)


def test_posterior_monte_carlo_and_symmetry():
    rng = np.random.default_rng(7)
    t1 = rng.beta(11, 6, size=200_000)
    t0 = rng.beta(4, 13, size=200_000)
    assert posterior_prob_better(10, 15, 3, 15) == pytest.approx(np.mean(t1 > t0), abs=0.005)
    assert posterior_prob_better(3, 15, 3, 15) == 0.5
    assert posterior_prob_better(0, 0, 0, 0) == 0.5
    p = posterior_prob_better(4, 10, 6, 20)
    assert p + posterior_prob_better(6, 20, 4, 10) == pytest.approx(1.0, abs=1e-9)


def test_too_few_trials_and_empty_arms():
    few = compare_binary(3, 4, 1, 4)
    assert few.p_value is None and few.test == "insufficient trials (n<5)"
    assert few.diff == pytest.approx(0.5) and few.diff_ci_low < 0.5 < few.diff_ci_high
    empty = compare_binary(0, 0, 3, 10)
    assert empty.p_value is None and math.isnan(empty.diff) and math.isnan(empty.diff_ci_low)
    assert one_sided_drop(10, 15, 1, 4) == (None, "insufficient trials (n<5)")
    assert consistency(1, 4, 10, 15) == (None, "insufficient trials (n<5)")
    with pytest.raises(ValueError):
        compare_binary(16, 15, 3, 15)


def test_extreme_counts():
    none = compare_binary(0, 15, 0, 15)
    assert none.p_value == 1.0 and none.diff == 0.0
    assert compare_binary(15, 15, 15, 15).p_value == 1.0
    separated = compare_binary(15, 15, 0, 15)
    assert separated.p_value < 1e-6 and separated.diff_ci_high == pytest.approx(1.0)
    big_none = compare_binary(0, 200, 0, 200)
    assert big_none.p_value == 1.0 and big_none.test == ASYMPTOTIC_TEST


def test_exact_max_n_switch_names_the_test():
    half = EXACT_MAX_N // 2
    at = compare_binary(half // 2 + 10, half, half // 2, half)
    above = compare_binary(half // 2 + 10, half + 1, half // 2, half)
    assert at.test == EXACT_TEST and above.test == ASYMPTOTIC_TEST
    assert "asymptotic" in above.test
    assert above.p_value == pytest.approx(at.p_value, rel=0.5)  # same evidence, close p


def test_holm_with_nones():
    assert holm([None, 0.01, None, 0.04]) == [None, 0.02, None, 0.04]
    assert holm([]) == [] and holm([None]) == [None]
    assert holm([float("nan"), 0.03]) == [None, 0.03]
    with pytest.raises(ValueError):
        holm([1.5])


def test_mcnemar_exact():
    pairs = [(True, False)] * 6 + [(True, True)] * 3 + [(False, False)] * 2
    assert mcnemar_exact(pairs) == pytest.approx(sps.binomtest(6, 6).pvalue)
    mixed = [(True, False)] * 5 + [(False, True)] * 1 + [(True, True)] * 4
    assert mcnemar_exact(mixed) == pytest.approx(sps.binomtest(1, 6).pvalue)
    assert mcnemar_exact([(True, True)] * 10) == 1.0
    assert mcnemar_exact([(True, False)] * 4) is None


def test_one_sided_drop_direction():
    drop, name = one_sided_drop(10, 15, 3, 15)  # baseline 10/15, candidate 3/15: a drop
    assert name == "boschloo-exact one-sided (lower)"
    assert drop == pytest.approx(sps.boschloo_exact([[3, 10], [12, 5]], alternative="less").pvalue)
    assert drop < PEG_P < 0.05
    rise, _ = one_sided_drop(3, 15, 10, 15)  # candidate better: no evidence of a drop
    assert rise > 0.99
    big_drop, big_name = one_sided_drop(120, 200, 90, 200)
    big_rise, _ = one_sided_drop(90, 200, 120, 200)
    assert "asymptotic" in big_name and big_drop < 0.01 and big_rise > 0.99


def test_consistency():
    assert consistency(10, 15, 10, 15) == (1.0, EXACT_TEST)
    p, name = consistency(3, 15, 10, 15)
    assert p == pytest.approx(PEG_P, abs=1e-6) and name == EXACT_TEST
    p, name = consistency(100, 200, 10, 20)
    assert name == "fisher-exact two-sided" and p > 0.5
    p, _ = consistency(20, 200, 10, 20)
    assert p < 1e-4


def test_wilson_interval_always_holds_the_rate():
    for n in range(1, 61):
        for k in range(n + 1):
            low, high = stats.wilson(k, n)
            assert 0.0 <= low <= k / n <= high <= 1.0, (k, n, low, high)
