"""The largest drop from the best value of a sweep, tested as what it is: a maximum.

Choosing the best value after seeing the data and testing it against each other value
(one-sided, Holm over the others) ignores the choice: on a flat sweep the best is the
luckiest, and the old rule said "significant drop" 12.5 % of the time at alpha 0.05. Here the
statistic is the range R = max_i k_i/n_i - min_i k_i/n_i (the largest drop from the best),
and its p-value is exact under H0 "every value has the same success rate", conditional on
the total successes K (a permutation test: the successes are exchangeable across the values,
so given K the counts are multivariate hypergeometric; the conditional test is exact for
every common rate).

P(R < r | K) sums over the value v the smallest rate takes: P(every rate in [v, v + r)) -
P(every rate in (v, v + r)); each is a convolution over the values of the binomial weights
C(n_i, k_i) of the allowed counts, normalised by the convolution over all counts (so no
C(N, K) is formed). O(values x groups x N x n).
"""

from __future__ import annotations

from typing import Any

from evo0_eval.stats.common import MIN_N, check_counts, insufficient

MAX_DROP_TEST = (
    "exact permutation test of the largest drop (max - min rate) given the total successes "
    "(multivariate hypergeometric; the choice of the best is accounted for)"
)
TIE = 1e-12


def _weights(n: int) -> Any:
    """C(n, k) / max_k C(n, k), k = 0..n: bounded, so the products do not overflow."""
    import numpy as np
    from scipy.special import gammaln

    k = np.arange(n + 1)
    logc = gammaln(n + 1) - gammaln(k + 1) - gammaln(n - k + 1)
    return np.exp(logc - logc.max())


def _mass(weights: list[Any], ns: list[int], total: int, keep: Any) -> float:
    """Sum over allocations with sum k_i = total and keep(k_i / n_i) of prod weights."""
    import numpy as np

    acc = np.ones(1)
    for w, n in zip(weights, ns):
        rates = np.arange(n + 1) / n
        acc = np.convolve(acc, np.where(keep(rates), w, 0.0))[: total + 1]
        if not acc.any():
            return 0.0
    return float(acc[total]) if len(acc) > total else 0.0


def max_drop_p(ks: list[int], ns: list[int]) -> float:
    """P_H0(range of the rates >= the observed range | total successes)."""
    import numpy as np

    for k, n in zip(ks, ns):
        check_counts(k, n)
    rates = [k / n for k, n in zip(ks, ns)]
    r_obs = max(rates) - min(rates)
    if r_obs <= TIE:
        return 1.0
    total = sum(ks)
    weights = [_weights(n) for n in ns]
    norm = _mass(weights, ns, total, lambda r: np.ones_like(r, bool))
    below = 0.0  # P(R < r_obs)
    for v in sorted({k / n for n in ns for k in range(n + 1)}):
        top = v + r_obs - TIE
        closed = _mass(weights, ns, total, lambda r, v=v, top=top: (r >= v - TIE) & (r < top))
        if closed == 0.0:
            continue
        opened = _mass(weights, ns, total, lambda r, v=v, top=top: (r > v + TIE) & (r < top))
        below += closed - opened
    return min(1.0, max(0.0, 1.0 - below / norm))


def max_drop(ks: list[int], ns: list[int]) -> tuple[float | None, str]:
    """(p, test) of the largest drop from the best value; no p below MIN_N trials a value."""
    if len(ks) < 2:
        return None, "no test: fewer than two scored values"
    if min(ns) < MIN_N:
        return None, insufficient()
    return max_drop_p(ks, ns), MAX_DROP_TEST
