"""Repeated confidence intervals for the paired rate difference of a group-sequential cell.

A repeated confidence interval (Jennison & Turnbull 1989, JRSS B 51:305; 2000, ch. 9) at
look k is the set of differences the look's test at boundary c_k does not reject; with the
boundaries of an alpha-spending design the intervals of all looks cover the true difference
*simultaneously* with probability >= 1 - alpha, so the one printed at whatever look the cell
stopped covers it too, whatever the stopping rule did.

The test inverted is exact: H: p_compared - p_baseline = delta on the paired multinomial of
n pairs, its tables (baseline-only, compared-only counts) ordered by Tango's paired score
statistic (Tango 1998, Stat Med 17:891; the statistic of `stats.paired.tango_interval`, which
reduces to McNemar's at delta = 0), each tail's p the largest over the nuisance P(baseline
only) on the null line (exact unconditional, as Chan & Zhang 1999 invert the unpaired score
test; Biometrics 55:1202), two-sided at the look's level 2(1 - Phi(c_k)). The asymptotic
score interval at the same level covered only 0.91 (n_max 10-20, rates near 0 and 1, or
every pair discordant), the Wald interval with a floored SE 0.65 at 0.0 vs 0.9, and the Wald
interval printed "+1.000 to +1.000" for 0/10 vs 10/10 (now about [+0.39, +1.00]). Numerics:
delta on a grid of `STEP`, each bound moved one step outwards; the nuisance on `NUISANCE`
points. Exact simultaneous coverage is enumerated in tests/stats/test_repeated_ci.py and
over the validity grid in benches/bench_repeated_ci.py (figures in docs/repeated-ci.md).
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any

STEP = 0.01  # grid of delta the tests are inverted on
NUISANCE = 31  # points of P(baseline only) each tail's supremum is taken over
TIE = 1e-9
RCI_METHOD = "repeated CI: exact inversion of the paired score (Tango) test at each look's level"


def discordant(pairs: list[tuple[int, int]]) -> tuple[int, int]:
    """(baseline only, compared only) successes among (baseline, compared) 0/1 pairs."""
    only_base = sum(1 for b, c in pairs if b and not c)
    only_comp = sum(1 for b, c in pairs if c and not b)
    return only_base, only_comp


def repeated_ci(only_base: int, only_comp: int, n: int, z: float) -> tuple[float, float]:
    """The interval for p_compared - p_baseline after n pairs at critical value z (the
    look's boundary on the normal scale); [-1, 1] where the look spends no alpha."""
    from scipy.stats import norm

    if n <= 0 or not math.isfinite(z) or not 0 <= only_base + only_comp <= n:
        return (-1.0, 1.0)
    low, high = interval_table(n, round(float(2 * norm.sf(z)), 12))
    return float(low[only_base, only_comp]), float(high[only_base, only_comp])


def score(delta: float, only_base: Any, only_comp: Any, n: int) -> Any:
    """Tango's score statistic of H: p_comp - p_base = delta for arrays of counts (the
    constrained variance of `stats.paired`, written for arrays)."""
    import numpy as np

    b, c = only_comp, only_base  # Tango's b: first (compared) only; c: second only
    w = -(b + c) + (2 * n - b + c) * delta
    q = (-w + np.sqrt(np.maximum(w * w + 8.0 * n * c * delta * (1.0 - delta), 0.0))) / (4 * n)
    var = np.maximum(n * (2.0 * q + delta * (1.0 - delta)), 0.0)
    num = b - c - n * delta
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(var > 0, num / np.sqrt(np.where(var > 0, var, 1.0)), np.sign(num) * np.inf)
    return np.where(num == 0, 0.0, t)


def _null_probs(delta: float, lb: Any, lc: Any, logm: Any, n: int) -> Any:
    """P(table) on the null line p_comp - p_base = delta, rows: the nuisance P(base only)."""
    import numpy as np

    q10 = np.linspace(max(0.0, -delta), (1.0 - delta) / 2, NUISANCE)[:, None]
    q01 = np.clip(q10 + delta, 0.0, 1.0)
    qn = np.clip(1.0 - q10 - q01, 0.0, 1.0)
    rest = n - lb - lc

    def term(k: Any, q: Any) -> Any:  # k log q with 0 log 0 = 0
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(k == 0, 0.0, k * np.log(q))

    return np.exp(logm + term(lb, q10) + term(lc, q01) + term(rest, qn))


@lru_cache(maxsize=128)
def interval_table(n: int, alpha: float) -> tuple[Any, Any]:
    """(low, high) arrays indexed [baseline only, compared only] for n pairs at level alpha:
    every table's interval at once (the tails need every table's probability anyway)."""
    import numpy as np
    from scipy.special import gammaln

    lb, lc = (a.ravel() for a in np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij"))
    keep = lb + lc <= n
    lb, lc = lb[keep], lc[keep]
    logm = gammaln(n + 1) - gammaln(lb + 1) - gammaln(lc + 1) - gammaln(n - lb - lc + 1)
    deltas = np.round(np.linspace(-1.0, 1.0, round(2 / STEP) + 1), 12)
    accept = np.zeros((len(lb), len(deltas)), bool)
    for j, d in enumerate(deltas):
        t = score(float(d), lb, lc, n)
        probs = _null_probs(float(d), lb, lc, logm, n)
        order = np.argsort(t, kind="stable")
        ts, cum = t[order], np.cumsum(probs[:, order], axis=1)
        below = cum[:, np.searchsorted(ts, t + TIE, side="right") - 1]  # P(T <= t)
        at = np.searchsorted(ts, t - TIE, side="left")
        above = cum[:, -1:] - np.where(at > 0, cum[:, np.maximum(at - 1, 0)], 0.0)  # P(T >= t)
        accept[:, j] = (below.max(0) > alpha / 2) & (above.max(0) > alpha / 2)
    some = accept.any(1)
    first = np.argmax(accept, 1)
    last = len(deltas) - 1 - np.argmax(accept[:, ::-1], 1)
    low = np.full((n + 1, n + 1), -1.0)
    high = np.full((n + 1, n + 1), 1.0)
    low[lb, lc] = np.where(some, np.clip(deltas[first] - STEP, -1.0, 1.0), -1.0)
    high[lb, lc] = np.where(some, np.clip(deltas[last] + STEP, -1.0, 1.0), 1.0)
    low.flags.writeable = high.flags.writeable = False
    return low, high


def look_ci(pairs: list[tuple[int, int]], z: float) -> tuple[float, float]:
    """The repeated CI after the (baseline, compared) pairs seen so far."""
    only_base, only_comp = discordant(pairs)
    return repeated_ci(only_base, only_comp, len(pairs), z)


def pair_probabilities(p_base: float, p_comp: float, rho: float) -> tuple[float, float, float]:
    """(P(baseline only), P(compared only), P(concordant)) of a pair with marginal rates
    p_base, p_comp and within-pair correlation rho (clipped to what the margins allow)."""
    both = p_base * p_comp + rho * math.sqrt(p_base * (1 - p_base) * p_comp * (1 - p_comp))
    both = min(max(both, max(0.0, p_base + p_comp - 1)), min(p_base, p_comp))
    only_b, only_c = p_base - both, p_comp - both
    return max(only_b, 0.0), max(only_c, 0.0), max(1.0 - only_b - only_c, 0.0)


def simultaneous_coverage(
    p_base: float,
    p_comp: float,
    rho: float,
    at: tuple[int, ...],
    zs: tuple[float, ...],
) -> float:
    """Exact P(the repeated CI covers p_comp - p_base at every look `at` (pair counts) with
    critical values `zs`): a lower bound on the coverage at the look any rule stops at.
    The discordant counts (baseline only, compared only) are pushed look to look through
    their trinomial increments; mass whose interval misses is dropped."""
    import numpy as np
    from scipy.stats import multinomial, norm

    qb, qc, qn = pair_probabilities(p_base, p_comp, rho)
    theta = p_comp - p_base
    alive = np.ones((1, 1))
    before = 0
    for n, z in zip(at, zs):
        alive = _advance(alive, n - before, (qb, qc, qn), multinomial)
        before = n
        if math.isfinite(z):
            low, high = interval_table(n, round(float(2 * norm.sf(z)), 12))
            alive[(theta < low - 1e-12) | (theta > high + 1e-12)] = 0.0
    return float(alive.sum())


def _advance(alive: Any, m: int, q: tuple[float, float, float], multinomial: Any) -> Any:
    """The law of the discordant counts m pairs later (a 2-D convolution)."""
    import numpy as np

    n0 = alive.shape[0] - 1
    out = np.zeros((n0 + m + 1, n0 + m + 1))
    i, j = np.meshgrid(np.arange(m + 1), np.arange(m + 1), indexing="ij")
    ok = i + j <= m
    kernel = np.zeros((m + 1, m + 1))
    kernel[ok] = multinomial.pmf(np.stack([i[ok], j[ok], m - i[ok] - j[ok]], axis=1), m, q)
    for a, b in zip(*np.nonzero(alive)):
        out[a : a + m + 1, b : b + m + 1] += alive[a, b] * kernel
    return out
