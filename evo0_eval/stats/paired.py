"""Paired arms (both policies run from the same initial condition): exact McNemar, Tango's
score interval for the difference, and the exact power of the McNemar test.

Notation: of n pairs, b had only the first policy succeed, c only the second; the difference
of success rates is ``(b - c) / n``. Only b, c and n are needed: the concordant pairs carry no
information about the difference, which is why the interval is Tango's (it depends on b, c, n
alone) rather than Newcombe's paired method 10, which needs the both/neither split.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from evo0_eval.stats.intervals import MIN_N, insufficient

MCNEMAR_TEST = "mcnemar-exact two-sided (binomial test of b among b + c at 0.5)"
TANGO = "tango score interval"


@dataclass(frozen=True)
class PairedComparison:
    diff: float
    diff_ci_low: float
    diff_ci_high: float
    p_value: float | None
    test: str
    interval: str = TANGO


def check_pairs(b: int, c: int, n: int) -> None:
    if n < 1 or b < 0 or c < 0 or b + c > n:
        raise ValueError(f"need b, c >= 0 and b + c <= n >= 1, got b={b}, c={c}, n={n}")


def mcnemar_p(b: int, c: int) -> float:
    """Two-sided exact McNemar p: the binomial test of b successes in b + c at 0.5.

    No discordant pair gives p = 1 (the data say nothing about a difference).
    """
    if b + c == 0:
        return 1.0
    from scipy.stats import binomtest

    return float(binomtest(b, b + c, 0.5, alternative="two-sided").pvalue)


def _tango_variance(delta: float, b: int, c: int, n: int) -> float:
    """n * Var(b - c) / n^2 under the constraint p_b - p_c = delta (Tango 1998, eq. for q21).

    The constrained maximum-likelihood p_c solves ``2n q^2 + W q - c delta (1 - delta) = 0``
    with ``W = -(b + c) + (2n - b + c) delta``; the variance of b - c is then
    ``n (2 q + delta (1 - delta))``.
    """
    w = -(b + c) + (2 * n - b + c) * delta
    disc = max(w * w + 8.0 * n * c * delta * (1.0 - delta), 0.0)
    q = (-w + math.sqrt(disc)) / (4.0 * n)
    return max(n * (2.0 * q + delta * (1.0 - delta)), 0.0)


def tango_interval(b: int, c: int, n: int, alpha: float = 0.05) -> tuple[float, float]:
    """Tango's asymptotic score interval for the paired difference (b - c) / n.

    Tango T. (1998), "Equivalence test and confidence interval for the difference in
    proportions for the paired-sample design", Stat Med 17:891-908; recommended by
    Newcombe (1998, Stat Med 17:2635) and Fagerland, Lydersen & Laake (2014) over Wald
    intervals, which collapse at b = c = 0. The bounds are the deltas where the score
    statistic ``(b - c - n delta) / sqrt(Var)`` equals +-z; solved with brentq on the
    numerator form, which stays finite at delta = +-1 where the variance vanishes.
    """
    check_pairs(b, c, n)
    from scipy.optimize import brentq
    from scipy.stats import norm

    z = float(norm.isf(alpha / 2))
    est = (b - c) / n

    def g(delta: float, sign: float) -> float:
        return (b - c - n * delta) - sign * z * math.sqrt(_tango_variance(delta, b, c, n))

    def root(sign: float, outer: float) -> float:
        if est == outer:
            return outer
        inner = est
        if g(inner, sign) * sign >= 0:  # zero variance at the estimate (b = c = 0)
            inner = est - sign * 1e-12
        return float(brentq(g, outer, inner, args=(sign,), xtol=1e-13, rtol=1e-13))

    return root(1.0, -1.0), root(-1.0, 1.0)


def compare_paired(b: int, c: int, n: int, alpha: float = 0.05) -> PairedComparison:
    """First vs second policy over n pairs; no p-value below the report's minimum n."""
    check_pairs(b, c, n)
    low, high = tango_interval(b, c, n, alpha)
    if n < MIN_N:
        return PairedComparison((b - c) / n, low, high, None, insufficient())
    return PairedComparison((b - c) / n, low, high, mcnemar_p(b, c), MCNEMAR_TEST)


def mcnemar_critical(m_max: int, alpha: float) -> Any:
    """``crit[m]``: with m discordant pairs, the test rejects iff b >= crit[m] or
    b <= m - crit[m] (crit = m + 1: never). Vectorised over m with binomial tails at 0.5,
    which is what ``binomtest`` computes for a symmetric null (checked in the tests)."""
    import numpy as np
    from scipy.stats import binom

    m = np.arange(m_max + 1)
    # isf gives the largest k with P(B > k) > alpha/2 ... up to rounding: search a window.
    guess = np.nan_to_num(binom.isf(alpha / 2, m, 0.5), nan=0.0).astype(int) + 1
    cand = guess[:, None] + np.arange(-3, 4)[None, :]
    ok = (
        (cand > m[:, None] / 2)
        & (cand <= m[:, None])
        & (2.0 * binom.sf(cand - 1, m[:, None], 0.5) <= alpha)
    )
    return np.where(ok.any(axis=1), np.where(ok, cand, m_max + 2).min(axis=1), m + 1)


def _pair_rates(p1: float, p2: float, discordant: float) -> tuple[float, float]:
    """P(only first) and P(only second) for marginal rates p1, p2 and discordant rate R."""
    d = p1 - p2
    pb, pc = (discordant + d) / 2, (discordant - d) / 2
    both, neither = p1 - pb, 1 - p1 - pc
    if min(pb, pc, both, neither) < -1e-12:
        raise ValueError(
            f"a discordant rate of {discordant:g} is impossible with rates {p1:g} and {p2:g} "
            f"(it must lie between |p1 - p2| = {abs(d):g} and "
            f"{min(p1 + p2, 2 - p1 - p2):g})"
        )
    return pb, pc


@dataclass(frozen=True)
class PairedPower:
    n: int | None
    power_achieved: float | None
    method: str


PAIRED_METHOD = (
    "exact enumeration: discordant pairs ~ Binomial(n, R), b | discordant ~ "
    "Binomial(m, p_b / R), two-sided exact McNemar at alpha"
)


def pairs_needed(
    p1: float, p2: float, discordant: float, target: float, alpha: float = 0.05, n_max: int = 5000
) -> PairedPower:
    """Smallest number of pairs whose exact McNemar power reaches ``target``.

    Exact power is not monotone in n (the discrete rejection boundary jumps), so n is
    searched upward from 2 and the FIRST n reaching the target is reported; a slightly larger
    n can have lower power. Below the report's minimum of 5 pairs there is no test (power 0).
    ``n`` is None when even n_max pairs fall short.
    """
    import numpy as np
    from scipy.stats import binom

    pb, _pc = _pair_rates(p1, p2, discordant)
    if discordant <= 0:
        return PairedPower(None, None, PAIRED_METHOD)
    q = pb / discordant
    m = np.arange(n_max + 1)
    crit = mcnemar_critical(n_max, alpha)
    reject_given_m = binom.sf(crit - 1, m, q) + np.where(
        m - crit >= 0, binom.cdf(m - crit, m, q), 0.0
    )
    for n in range(max(2, MIN_N), n_max + 1):
        power = float(binom.pmf(m[: n + 1], n, discordant) @ reject_given_m[: n + 1])
        if power >= target:
            return PairedPower(n, power, PAIRED_METHOD)
    return PairedPower(None, None, PAIRED_METHOD)


def paired_power(p1: float, p2: float, discordant: float, n: int, alpha: float = 0.05) -> float:
    """Exact power of the two-sided McNemar test with n pairs (0 below the report's minimum)."""
    import numpy as np
    from scipy.stats import binom

    pb, _ = _pair_rates(p1, p2, discordant)
    if n < MIN_N or discordant <= 0:
        return 0.0
    m = np.arange(n + 1)
    crit = mcnemar_critical(n, alpha)
    q = pb / discordant
    given = binom.sf(crit - 1, m, q) + np.where(m - crit >= 0, binom.cdf(m - crit, m, q), 0.0)
    return float(binom.pmf(m, n, discordant) @ given)


STRATIFIED_TEST = (
    "stratified mcnemar exact two-sided (binomial test of the discordant pairs' directions "
    "over every cell)"
)


def compare_paired_strata(
    strata: list[tuple[int, int, int]], alpha: float = 0.05
) -> PairedComparison:
    """The pooled paired test over several cells: each stratum is (b, c, n) of one cell.

    Each pair is its own stratum of the Mantel-Haenszel test for matched pairs (Breslow &
    Day 1980, sec. 5.2), so stratifying further by cell changes nothing: the MH statistic is
    McNemar's on the totals, ``(B - C)^2 / (B + C)``. Its exact conditional form is what this
    computes: given the discordant pairs, under H0 each one's direction is a fair coin
    whatever the cell, so B among B + C is Binomial(B + C, 1/2) and the two-sided binomial
    test is exact at any size. The pooled difference is the MH risk difference with the pairs
    as strata, ``(B - C) / N``, and its interval Tango's on the totals."""
    strata = [s for s in strata if s[2] > 0]
    for b, c, n in strata:
        check_pairs(b, c, n)
    b, c, n = (sum(s[i] for s in strata) for i in range(3))
    if n == 0:
        return PairedComparison(math.nan, math.nan, math.nan, None, insufficient())
    res = compare_paired(b, c, n, alpha)
    if res.p_value is None:
        return res
    return PairedComparison(
        res.diff, res.diff_ci_low, res.diff_ci_high, res.p_value, STRATIFIED_TEST
    )
