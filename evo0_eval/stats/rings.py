"""Statistics for ordinal ring scores (0..max): bootstrap means, Brunner-Munzel comparisons.

Ring scores are ordinal with many ties, so the comparison test is Brunner-Munzel (no equal
variance or continuity assumption); means get bootstrap intervals because a 0-5 score's mean
is far from normal at n = 15. Scores are never pooled with success rates.
All resampling uses the caller's ``numpy.random.Generator``.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from typing import Any, Literal

from evo0_eval.stats.common import MIN_N, Comparison, insufficient

BM_TEST = "brunner-munzel two-sided (t approximation)"
PERMUTATION_RESAMPLES = 9999
PERMUTATION_TEST = (
    "permutation test on mean ranks two-sided, {how} "
    "(brunner-munzel undefined: no within-group spread)"
)
ALL_EQUAL_TEST = "no test: all scores equal (p = 1)"


def _bootstrap_ci(
    data: tuple[Any, ...], statistic: Callable[..., Any], rng: Any, n_resamples: int, alpha: float
) -> tuple[float, float]:
    """BCa interval; percentile where BCa is undefined (e.g. a near-degenerate sample)."""
    from scipy.stats import bootstrap

    for method in ("BCa", "percentile"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = bootstrap(
                data,
                statistic,
                n_resamples=n_resamples,
                confidence_level=1 - alpha,
                method=method,
                vectorized=True,
                rng=rng,
            )
        low, high = float(res.confidence_interval.low), float(res.confidence_interval.high)
        if math.isfinite(low) and math.isfinite(high):
            return (low, high)
    return (math.nan, math.nan)


def _mean(x: Any, axis: int = -1) -> Any:
    import numpy as np

    return np.mean(x, axis=axis)


def _mean_diff(x: Any, y: Any, axis: int = -1) -> Any:
    import numpy as np

    return np.mean(x, axis=axis) - np.mean(y, axis=axis)


def ring_mean_ci(
    scores: Sequence[int], *, rng: Any, n_resamples: int = 2000, alpha: float = 0.05
) -> tuple[float, float, float]:
    """(mean, low, high) with a BCa bootstrap interval.

    Empty -> all nan; one score -> (score, nan, nan); a constant sample -> (mean, nan, nan):
    resampling it gives a zero-width interval, which would claim a certainty 15 trials do not
    have (the report says "all trials scored X" instead).
    """
    import numpy as np

    x = np.asarray(scores, dtype=float)
    if x.size == 0:
        return (math.nan, math.nan, math.nan)
    mean = float(x.mean())
    if x.size == 1:
        return (mean, math.nan, math.nan)
    if np.all(x == x[0]):
        return (mean, math.nan, math.nan)
    low, high = _bootstrap_ci((x,), _mean, rng, n_resamples, alpha)
    return (mean, low, high)


def _diff_ci(x: Any, y: Any, rng: Any, n_resamples: int, alpha: float) -> tuple[float, float]:
    import numpy as np

    if x.size < 2 or y.size < 2:
        return (math.nan, math.nan)
    if np.all(x == x[0]) and np.all(y == y[0]):
        return (math.nan, math.nan)  # no zero-width interval from two constant samples
    return _bootstrap_ci((x, y), _mean_diff, rng, n_resamples, alpha)


def _rank_permutation_p(
    x: Any, y: Any, rng: Any, alternative: Literal["two-sided", "less"] = "two-sided"
) -> tuple[float, str]:
    """Permutation p on the difference of mean ranks (two-sided unless `alternative`).

    Exact when the partitions number at most PERMUTATION_RESAMPLES (scipy enumerates them),
    else Monte Carlo, whose p is never below 1/(resamples+1): conservative, never zero.
    """
    import numpy as np
    from scipy.stats import permutation_test, rankdata

    def statistic(a: Any, b: Any, axis: int = -1) -> Any:
        ranks = rankdata(np.concatenate([a, b], axis=axis), axis=axis)
        na = a.shape[axis]
        return ranks[..., :na].mean(axis=-1) - ranks[..., na:].mean(axis=-1)

    res = permutation_test(
        (x, y),
        statistic,
        permutation_type="independent",
        vectorized=True,
        n_resamples=PERMUTATION_RESAMPLES,
        alternative=alternative,
        rng=rng,
    )
    exact = math.comb(x.size + y.size, x.size) <= PERMUTATION_RESAMPLES
    how = "exact" if exact else f"monte carlo {PERMUTATION_RESAMPLES} resamples"
    return float(min(res.pvalue, 1.0)), PERMUTATION_TEST.format(how=how)


def _ring_p(x: Any, y: Any, rng: Any) -> tuple[float, str]:
    import numpy as np
    from scipy.stats import brunnermunzel

    pooled = np.concatenate([x, y])
    if np.all(pooled == pooled[0]):
        return 1.0, ALL_EQUAL_TEST
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = brunnermunzel(x, y, alternative="two-sided", distribution="t")
    if math.isfinite(res.pvalue):
        return float(res.pvalue), BM_TEST
    return _rank_permutation_p(x, y, rng)


def ring_p(x: Any, y: Any, rng: Any) -> tuple[float, str]:
    """The report's two-sided p of compared scores `x` against baseline scores `y` (Brunner-
    Munzel, or the permutation test where it is undefined), for the ring power model to
    simulate the very test the report runs."""
    import numpy as np

    return _ring_p(np.asarray(x, float), np.asarray(y, float), rng)


def compare_rings(
    scores1: Sequence[int],
    scores0: Sequence[int],
    *,
    rng: Any,
    n_resamples: int = 2000,
    alpha: float = 0.05,
) -> Comparison:
    """Compared policy's ring scores (1) vs the baseline's (0).

    diff = mean1 - mean0 with a bootstrap interval; two-sided Brunner-Munzel p. When the
    Brunner-Munzel variance estimate is zero (e.g. 5,5,5 vs 0,0,0) its statistic is infinite
    and scipy returns nan, so a permutation test on mean ranks answers instead (named in test).
    """
    import numpy as np

    x = np.asarray(scores1, dtype=float)
    y = np.asarray(scores0, dtype=float)
    diff = float(x.mean() - y.mean()) if x.size and y.size else math.nan
    low, high = _diff_ci(x, y, rng, n_resamples, alpha)
    if min(x.size, y.size) < MIN_N:
        return Comparison(diff, low, high, None, insufficient())
    p, test = _ring_p(x, y, rng)
    return Comparison(diff, low, high, p, test)


def one_sided_ring_drop(
    scores_base: Sequence[int], scores_cand: Sequence[int], *, rng: Any
) -> tuple[float | None, str]:
    """p for "the candidate's ring scores are stochastically LOWER than the baseline's":
    Brunner-Munzel with ``alternative="less"`` (candidate first); a one-sided permutation
    test on mean ranks when its variance estimate is zero."""
    import numpy as np
    from scipy.stats import brunnermunzel

    x = np.asarray(scores_cand, dtype=float)
    y = np.asarray(scores_base, dtype=float)
    if min(x.size, y.size) < MIN_N:
        return None, insufficient()
    pooled = np.concatenate([x, y])
    if np.all(pooled == pooled[0]):
        return 1.0, ALL_EQUAL_TEST
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = brunnermunzel(x, y, alternative="less", distribution="t").pvalue
    if math.isfinite(p):
        return float(p), "brunner-munzel one-sided (lower, t approximation)"
    p_perm, _ = _rank_permutation_p(x, y, rng, alternative="less")
    return p_perm, "permutation test on mean ranks one-sided (lower; brunner-munzel undefined)"
