"""Statistics for binary cells: pure functions over counts, every number from scipy or
statsmodels, or from a cited closed form the tests check against statsmodels.

Conventions: policy "1" is the compared policy, "0" the baseline; ``diff = p1 - p0``.
Exact tests run when both arms together hold at most ``EXACT_MAX_N`` trials; above that an
asymptotic test runs instead, and every result names the test it used in ``test``.

Boschloo's test treats the two arms as independent binomials with fixed trial numbers, so the
2x2 table handed to scipy has one *column* per arm (scipy's convention); a row-per-arm table
would condition on the success total instead and give a different (wrong) p-value.

Ring-score statistics live in :mod:`evo0_eval.stats.rings`; what both share (the
`Comparison` type, `MIN_N`, Holm) in :mod:`evo0_eval.stats.common`.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from evo0_eval.stats.common import MIN_N, Comparison, insufficient
from evo0_eval.stats.common import check_counts as _check_counts

EXACT_MAX_N = 120
"""Largest ``n1 + n0`` for which Boschloo's exact test runs; above it the score test runs.

Boschloo enumerates all (n1+1)(n0+1) tables for each nuisance value, so its cost grows
quadratically, and steeply past 160. 120 keeps every call short even on a busy machine and
covers 60 trials per arm (the paper uses 10-20); the timings per size are in
docs/performance.md.
"""

EXACT_TEST = "boschloo-exact two-sided"
ASYMPTOTIC_TEST = "score z-test two-sided (asymptotic)"


@dataclass(frozen=True)
class PooledResult:
    p_value: float | None
    test: str
    odds_ratio: float | None  # Mantel-Haenszel pooled odds ratio; None when not finite


def wilson(k: int, n: int, alpha: float = 0.05) -> tuple[float, float]:
    """Wilson score interval; honest coverage even at k = 0 or k = n, unlike the Wald interval."""
    _check_counts(k, n)
    if n == 0:
        return (math.nan, math.nan)
    from scipy.stats import binomtest

    ci = binomtest(k, n).proportion_ci(confidence_level=1 - alpha, method="wilson")
    low, high = ci.low, ci.high
    # The interval always holds k/n; rounding can leave the bound 1e-16 short at k = 0 or n.
    rate = k / n
    return (float(min(max(low, 0.0), rate)), float(max(min(high, 1.0), rate)))


def _table(k1: int, n1: int, k0: int, n0: int) -> list[list[int]]:
    """Column per arm (compared first), rows success/failure: scipy's Boschloo layout."""
    return [[k1, k0], [n1 - k1, n0 - k0]]


def _no_variation(k1: int, n1: int, k0: int, n0: int) -> bool:
    """All trials succeeded or all failed: every test statistic is 0/0, the data say nothing."""
    return k1 + k0 in (0, n1 + n0)


def newcombe_diff_ci(
    k1: int, n1: int, k0: int, n0: int, alpha: float = 0.05
) -> tuple[float, float]:
    """Newcombe hybrid-score interval for p1 - p0 (nan when an arm is empty): Newcombe
    (1998, Statistics in Medicine 17:873, method 10) from each arm's Wilson interval, as
    statsmodels' `confint_proportions_2indep(method="newcomb")` computes it (the tests check
    the two agree) without importing statsmodels and pandas for one formula."""
    if n1 == 0 or n0 == 0:
        return (math.nan, math.nan)
    p1, p0 = k1 / n1, k0 / n0
    l1, u1 = _wilson_raw(k1, n1, alpha)
    l0, u0 = _wilson_raw(k0, n0, alpha)
    diff = p1 - p0
    low = diff - math.sqrt((p1 - l1) ** 2 + (u0 - p0) ** 2)
    high = diff + math.sqrt((u1 - p1) ** 2 + (p0 - l0) ** 2)
    return (float(low), float(high))


def _wilson_raw(k: int, n: int, alpha: float) -> tuple[float, float]:
    """The Wilson bounds as the formula gives them (Newcombe's method uses them unclipped)."""
    from scipy.stats import norm

    z = float(norm.isf(alpha / 2))
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return centre - half, centre + half


def _score_test(k1: int, n1: int, k0: int, n0: int, alternative: str) -> float:
    from statsmodels.stats.proportion import test_proportions_2indep

    if _no_variation(k1, n1, k0, n0):
        return 1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # unused ratio/odds side results at k=0
        res = test_proportions_2indep(
            k1, n1, k0, n0, method="score", compare="diff", alternative=alternative
        )
    return float(res.pvalue)


def _boschloo(
    k1: int, n1: int, k0: int, n0: int, alternative: Literal["two-sided", "less", "greater"]
) -> float:
    from scipy.stats import boschloo_exact

    if _no_variation(k1, n1, k0, n0):
        return 1.0  # the only table with these margins: scipy agrees, skip the search
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        res = boschloo_exact(_table(k1, n1, k0, n0), alternative=alternative)
    return float(min(max(res.pvalue, 0.0), 1.0))


def _two_sided_p(k1: int, n1: int, k0: int, n0: int) -> tuple[float, str]:
    if n1 + n0 <= EXACT_MAX_N:
        return _boschloo(k1, n1, k0, n0, "two-sided"), EXACT_TEST
    return _score_test(k1, n1, k0, n0, "two-sided"), ASYMPTOTIC_TEST


def compare_binary(k1: int, n1: int, k0: int, n0: int, *, alpha: float = 0.05) -> Comparison:
    """Compared policy (k1/n1) vs baseline (k0/n0): difference, Newcombe CI, two-sided p."""
    _check_counts(k1, n1)
    _check_counts(k0, n0)
    diff = k1 / n1 - k0 / n0 if n1 and n0 else math.nan
    low, high = newcombe_diff_ci(k1, n1, k0, n0, alpha)
    if min(n1, n0) < MIN_N:
        return Comparison(diff, low, high, None, insufficient())
    p, test = _two_sided_p(k1, n1, k0, n0)
    return Comparison(diff, low, high, p, test)


def posterior_prob_better(k1: int, n1: int, k0: int, n0: int) -> float:
    """P(theta1 > theta0) under independent Beta(1+k, 1+n-k) posteriors (uniform priors).

    Exact for integer parameters: Evan Miller's finite sum ("Formulas for Bayesian A/B
    testing", 2015; Cook 2005, "Exact calculation of beta inequalities"), in log space. Four
    equivalent sums exist (swap the arms and take the complement, or mirror theta -> 1 -
    theta); the shortest is used, so a 10,000-trial cell costs at most a few thousand terms
    instead of an adaptive quadrature (docs/performance.md). Checked against quadrature and simulation in
    tests/report/stats/test_binary.py.
    """
    _check_counts(k1, n1)
    _check_counts(k0, n0)
    a1, b1, a0, b0 = 1 + k1, 1 + n1 - k1, 1 + k0, 1 + n0 - k0
    if (a1, b1) == (a0, b0):
        return 0.5
    sums = (
        (a1, (a1, b1, a0, b0), False),
        (b0, (b0, a0, b1, a1), False),
        (a0, (a0, b0, a1, b1), True),
        (b1, (b1, a1, b0, a0), True),
    )
    _, args, complement = min(sums, key=lambda s: s[0])
    value = _beta_greater(*args)
    value = 1.0 - value if complement else value
    return float(min(max(value, 0.0), 1.0))


def _beta_greater(a_b: int, b_b: int, a_a: int, b_a: int) -> float:
    """P(X_B > X_A) for X_B ~ Beta(a_b, b_b), X_A ~ Beta(a_a, b_a): a_b positive terms."""
    import numpy as np
    from scipy.special import betaln

    i = np.arange(a_b, dtype=float)
    terms = betaln(a_a + i, b_a + b_b) - np.log(b_b + i) - betaln(1 + i, b_b) - betaln(a_a, b_a)
    top = terms.max()
    return float(np.exp(top) * np.exp(terms - top).sum())


def mcnemar_exact(pairs: Sequence[tuple[bool, bool]]) -> float | None:
    """Exact McNemar p over (policy, baseline) outcomes from the same initial condition.

    None with fewer than MIN_N pairs. No discordant pair gives p = 1.
    """
    if len(pairs) < MIN_N:
        return None
    from scipy.stats import binom

    only1 = sum(1 for a, b in pairs if a and not b)
    only0 = sum(1 for a, b in pairs if b and not a)
    # The exact McNemar test is the two-sided binomial test of the discordant pairs at 1/2
    # (McNemar 1947; statsmodels' `mcnemar(exact=True)` computes the same doubled tail).
    return float(min(1.0, 2 * binom.cdf(min(only1, only0), only1 + only0, 0.5)))


def pooled_stratified(strata: Sequence[tuple[int, int, int, int]]) -> PooledResult:
    """Cochran-Mantel-Haenszel test (continuity-corrected) across a table's binary cells.

    Each stratum is (k1, n1, k0, n0). Strata with an empty arm (zero row) or without variation
    (all successes or all failures: zero column) carry no information under the CMH null and
    would make statsmodels divide by zero, so they are dropped and the count is named in
    ``test``. Nothing informative left gives p=None with the reason.
    """
    for k1, n1, k0, n0 in strata:
        _check_counts(k1, n1)
        _check_counts(k0, n0)
    used = [s for s in strata if s[1] > 0 and s[3] > 0 and not _no_variation(*s)]
    name = (
        f"cochran-mantel-haenszel (continuity-corrected; "
        f"{len(used)} of {len(strata)} strata informative)"
    )
    if not used:
        why = "no strata" if not strata else "no informative strata (empty arm or no variation)"
        return PooledResult(None, f"cochran-mantel-haenszel: {why}", None)
    tables = [[[k1, n1 - k1], [k0, n0 - k0]] for k1, n1, k0, n0 in used]
    p = _corrected_cmh_p(tables)
    odds = _mantel_haenszel_odds(tables)
    return PooledResult(min(max(p, 0.0), 1.0), name, odds)


def _mantel_haenszel_odds(tables: list[list[list[int]]]) -> float | None:
    """The Mantel-Haenszel pooled odds ratio, sum(a d / n) / sum(b c / n) (Mantel & Haenszel
    1959; statsmodels' `StratifiedTable.oddsratio_pooled`, which the tests compare it with);
    None when it is not finite."""
    num = den = 0.0
    for (a, b), (c, d) in tables:
        n = a + b + c + d
        num += a * d / n
        den += b * c / n
    if den == 0.0:
        return None
    return num / den


def _corrected_cmh_p(tables: list[list[list[int]]]) -> float:
    """The continuity-corrected CMH p with the correction's guard: the statistic is
    (max(0, |sum(a - E[a])| - 1/2))^2 / sum(var a) (Mantel & Haenszel 1959; Agresti,
    Categorical Data Analysis, 3rd ed., sec. 6.4). statsmodels' `test_null_odds(correction=True)`
    subtracts the 1/2 without the max, so |sum| < 1/2 squares a negative number into a spurious
    "significant" statistic (25/26 vs 1/1: p 0.014 against 0.84 uncorrected); elsewhere the two
    agree (tests/report/stats/test_cmh_guard.py checks both)."""
    from scipy.stats import chi2

    diff = var = 0.0
    for (a, b), (c, d) in tables:
        n = a + b + c + d
        diff += a - (a + b) * (a + c) / n
        var += (a + b) * (c + d) * (a + c) * (b + d) / (n * n * (n - 1))
    if var <= 0.0:
        return 1.0
    shifted = max(0.0, abs(diff) - 0.5)
    return float(chi2.sf(shifted * shifted / var, 1))


def one_sided_drop(k_base: int, n_base: int, k_cand: int, n_cand: int) -> tuple[float | None, str]:
    """p-value for "the candidate's success rate is LOWER than the baseline campaign's".

    Boschloo with the candidate in the first column and ``alternative="less"`` (H1: p_cand <
    p_base); score test (``alternative="smaller"``) above EXACT_MAX_N.
    """
    _check_counts(k_base, n_base)
    _check_counts(k_cand, n_cand)
    if min(n_base, n_cand) < MIN_N:
        return None, insufficient()
    if n_base + n_cand <= EXACT_MAX_N:
        return _boschloo(k_cand, n_cand, k_base, n_base, "less"), "boschloo-exact one-sided (lower)"
    return (
        _score_test(k_cand, n_cand, k_base, n_base, "smaller"),
        "score z-test one-sided (lower, asymptotic)",
    )


def consistency(k: int, n: int, k_ref: int, n_ref: int) -> tuple[float | None, str]:
    """Two-sided exact test that a reproduction's k/n is consistent with a published k_ref/n_ref.

    Boschloo up to EXACT_MAX_N trials in total, Fisher's exact test (cheap at any size) above.
    A small p says the reproduction differs from the paper.
    """
    _check_counts(k, n)
    _check_counts(k_ref, n_ref)
    if min(n, n_ref) < MIN_N:
        return None, insufficient()
    if n + n_ref <= EXACT_MAX_N:
        return _boschloo(k, n, k_ref, n_ref, "two-sided"), EXACT_TEST
    from scipy.stats import fisher_exact

    # scipy takes any array_like table; its stubs name only ndarrays
    p = fisher_exact(_table(k, n, k_ref, n_ref), alternative="two-sided").pvalue  # type: ignore[arg-type]
    return float(min(p, 1.0)), "fisher-exact two-sided"
