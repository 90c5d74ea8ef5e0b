"""Power, trials needed and minimum detectable effect for two independent arms of n trials,
for the test the report runs on them.

The report runs the two-sided Boschloo exact test while both arms together hold at most
``EXACT_MAX_N`` (120) trials, i.e. up to 60 per arm, and the asymptotic score z-test above.
So power here is the exact power of Boschloo's test up to 60 per arm (both binomials
enumerated against its rejection region, :mod:`evo0_eval.stats.region`) and the normal
approximation of the score test's power above; ``method`` says which. Below the report's
minimum of 5 trials per arm no test runs: power 0.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from evo0_eval.stats import region
from evo0_eval.stats.intervals import EXACT_MAX_N, MIN_N

EXACT_PER_ARM = EXACT_MAX_N // 2
EXACT_METHOD = "exact enumeration against the two-sided Boschloo rejection region"
NORMAL_METHOD = (
    "normal approximation of the two-sided score z-test (the report's test above "
    f"{EXACT_PER_ARM} trials per arm)"
)


@dataclass(frozen=True)
class PowerResult:
    n: int
    power_achieved: float
    method: str


@dataclass(frozen=True)
class MdeResult:
    p2_up: float | None
    p2_down: float | None
    n: int
    method: str


def exact_power(p1: float, p2: float, n: int, alpha: float = 0.05) -> float:
    """P(the two-sided Boschloo test rejects) when the arms' true rates are p1 and p2."""
    return _exact_curve(p1, n, alpha)(p2)


def _exact_curve(p1: float, n: int, alpha: float) -> Callable[[float], float]:
    """p2 -> the exact power at (p1, p2, n): ``pmf(p1) @ R @ pmf(p2)``. The bisections of
    :func:`mde` hold p1 and n while p2 moves, so the left half of that product is taken once
    per curve; the product is still evaluated left to right, so every value is the same."""
    import numpy as np
    from scipy.stats import binom

    if n < MIN_N:
        return lambda p2: 0.0
    x = np.arange(n + 1)
    left = binom.pmf(x, n, p1) @ region.region_matrix(region.thresholds(n, alpha))
    return lambda p2: float(left @ binom.pmf(x, n, p2))


def normal_power(p1: float, p2: float, n: int, alpha: float = 0.05) -> float:
    """Normal approximation of the score test's power, n per arm: the statistic's null sd
    uses the pooled rate, its alternative sd the two rates (both tails counted). The normal
    cdf and its inverse are scipy.special's ufuncs, which `scipy.stats.norm` itself calls:
    the same values, without the distribution machinery's cost per scalar call (the
    report's minimum-detectable-effect bisections make hundreds of these calls)."""
    from scipy.special import ndtr, ndtri

    z = -float(ndtri(alpha / 2))
    pbar = (p1 + p2) / 2
    sd0 = math.sqrt(2 * pbar * (1 - pbar))
    sd1 = math.sqrt(p1 * (1 - p1) + p2 * (1 - p2))
    shift = abs(p1 - p2) * math.sqrt(n)
    if sd1 == 0:
        return 1.0 if shift > z * sd0 else 0.0
    return float(ndtr((shift - z * sd0) / sd1) + ndtr((-shift - z * sd0) / sd1))


def power(p1: float, p2: float, n: int, alpha: float = 0.05) -> PowerResult:
    """Power at n per arm, exact where the report's test is exact."""
    if n <= EXACT_PER_ARM:
        return PowerResult(n, exact_power(p1, p2, n, alpha), EXACT_METHOD)
    return PowerResult(n, normal_power(p1, p2, n, alpha), NORMAL_METHOD)


def power_upper_bound(p1: float, p2: float, n: int, alpha: float = 0.05) -> float:
    """A cheap upper bound on the exact power, used to skip n that cannot reach a target.

    Say p1 < p2 (the region is symmetric). The "less" half of the region has size at most
    alpha/2 at every null point (p0, p0), so by Neyman-Pearson its power is at most that of
    the most powerful randomised level-alpha/2 test of (p0, p0) against (p1, p2); the other
    half rejects with probability at most alpha/2 under p1 < p2 (its region is monotone).
    The minimum over a few p0 is taken. Both levels are inflated by 20 % so scipy's
    numerical maximisation over the nuisance parameter cannot make the bound too small.
    """
    import numpy as np
    from scipy.stats import binom

    lo, hi = sorted((p1, p2))
    if lo == hi:
        return 1.0
    level = 1.2 * alpha / 2
    x = np.arange(n + 1)
    la = (binom.logpmf(x, n, lo)[:, None] + binom.logpmf(x, n, hi)[None, :]).ravel()
    best = 1.0
    for p0 in np.linspace(lo, hi, 9)[1:-1]:
        l0 = (binom.logpmf(x, n, p0)[:, None] + binom.logpmf(x, n, p0)[None, :]).ravel()
        order = np.argsort(l0 - la, kind="stable")  # largest likelihood ratio first
        f0, f1 = np.exp(l0[order]), np.exp(la[order])
        cum = np.cumsum(f0)
        k = int(np.searchsorted(cum, level, side="right"))
        bound = float(f1[:k].sum())
        if k < len(f0):
            bound += float(f1[k]) * (level - (cum[k - 1] if k else 0.0)) / float(f0[k])
        best = min(best, bound + level)
    return best


def trials_needed(p1: float, p2: float, target: float = 0.8, alpha: float = 0.05) -> PowerResult:
    """Smallest n per arm whose power reaches ``target``.

    Exact power is not monotone in n (the discrete rejection region jumps), so n is searched
    upward from 2 and the FIRST n reaching the target is reported; a slightly larger n may
    have a little less power. n whose :func:`power_upper_bound` is below the target are
    skipped without computing their region. Above 60 per arm the normal approximation is
    monotone and solved in closed form, then checked step by step.
    """
    if p1 == p2:
        raise ValueError("the two rates must differ")
    for n in range(max(2, MIN_N), EXACT_PER_ARM + 1):
        if power_upper_bound(p1, p2, n, alpha) < target:
            continue
        got = exact_power(p1, p2, n, alpha)
        if got >= target:
            return PowerResult(n, got, EXACT_METHOD)
    from scipy.stats import norm

    pbar = (p1 + p2) / 2
    za, zb = float(norm.isf(alpha / 2)), float(norm.isf(1 - target))
    sd0 = math.sqrt(2 * pbar * (1 - pbar))
    sd1 = math.sqrt(p1 * (1 - p1) + p2 * (1 - p2))
    guess = ((za * sd0 + max(zb, 0.0) * sd1) / abs(p1 - p2)) ** 2
    n = max(EXACT_PER_ARM + 1, int(guess) - 3)
    while normal_power(p1, p2, n, alpha) < target:
        n += 1
    return PowerResult(n, normal_power(p1, p2, n, alpha), NORMAL_METHOD)


def mde(p1: float, n: int, target: float = 0.8, alpha: float = 0.05) -> MdeResult:
    """The smallest rate above p1 (and the largest below) that n per arm detect with power
    ``target``, by bisection on p2 with :func:`power`; None where even p2 = 1 (or 0) falls
    short. Bisection assumes one crossing of the target, true for targets well above alpha
    (power rises with |p2 - p1| on each side; the opposite half-region adds at most alpha/2).
    """
    method = EXACT_METHOD if n <= EXACT_PER_ARM else NORMAL_METHOD
    return MdeResult(
        _bisect(p1, 1.0, n, target, alpha), _bisect(p1, 0.0, n, target, alpha), n, method
    )


def _bisect(p1: float, end: float, n: int, target: float, alpha: float) -> float | None:
    """The crossing of :func:`power` with the target between p1 and end (its values, one
    curve for p1 and n)."""
    if n <= EXACT_PER_ARM:
        curve = _exact_curve(p1, n, alpha)
    else:
        curve = lambda p2: normal_power(p1, p2, n, alpha)  # noqa: E731 - one line each way
    if p1 == end or curve(end) < target:
        return None
    near, far = p1, end  # power(near) < target <= power(far)
    for _ in range(40):
        mid = (near + far) / 2
        if curve(mid) >= target:
            far = mid
        else:
            near = mid
    return far
