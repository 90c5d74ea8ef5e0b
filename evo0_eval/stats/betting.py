"""`stopping: {rule: betting}` — a sequential test on the paired score *differences* that
keeps the partial credit of ring and staged scores (a ring 4 against a ring 1 counts more
than a ring 4 against a ring 3), anytime-valid by Ville's inequality.

Each complete pair gives X = (compared score − baseline score) / max ∈ [−1, 1] (rings: the
ring difference over the ring `max`; stages: the difference in stages passed over the number
of stages; binary: the success difference). The null is H0: E[X_i | the pairs before] = 0 —
the two policies score the same on average — which holds whenever the two outcomes of a pair
are exchangeable (the sign rules' null), whatever the tie rate and whatever the dependence
between the two outcomes of a pair, and also for non-exchangeable pairs of equal mean.

The e-process is Waudby-Smith & Ramdas's diversified Kelly betting ("Estimating means of
bounded random variables by betting", JRSS-B 86(1), 2024, sec. 5.3 "dKelly"), two-sided:

    K_t = 1/(2G) · Σ_j [ Π_{i≤t} (1 + λ_j X_i) + Π_{i≤t} (1 − λ_j X_i) ],   λ_j = j/(G+1)

a mixture of constant-bet wealth processes on a grid of G = 19 bets (0.05 … 0.95) each way.
Each product is a nonnegative martingale under H0 (1 ± λX ≥ 1 − λ > 0 and E[X] = 0), so
their average is too, with K_0 = 1; Ville's inequality gives P_H0(sup_t K_t ≥ 1/α) ≤ α at
every stopping time, for every law of X with conditional mean 0 — no calibration to a worst
case is needed, and none is made: the threshold is 1/α at every n_max. The direction claimed
is that of the larger half; claiming "better" needs Σ_j Π(1 + λ_j X_i)/(2G) ≥ 1/α − (the
other half) and the "+" half alone is a supermartingale whenever E[X] ≤ 0, so a wrong
direction is claimed with probability at most α as well. The p-value min(1, 1/max_s K_s) is
anytime-valid (Ramdas, Grünwald, Vovk & Shafer 2023, Statistical Science 38(4)).

A constant-bet product depends only on the multiset of the X seen, not on their order, so
the null crossing probability of a law on a few values is an exact dynamic programme over
the counts of each value (`exact_size`), which the tests and benches use to check the
implementation at the laws that hardest test a bounded-mean test (all pairs discordant,
two-point skewed laws, many ties).

**Futility**: the rule stops as futile once even every remaining pair at the best value for
each half (X = +1 for the "+" half, −1 for the "−" half) cannot lift K to 1/α by n_max; that
upper bound only removes paths that cannot reject, so the size still holds.

Pure: imports nothing else of evo0_eval but the `Look` of `stats.sequential`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import lru_cache
from typing import Any

from evo0_eval.stats.sequential import Look

BETTING = "betting"
GRID = 19  # constant bets per direction: λ_j = j / (GRID + 1), 0.05 … 0.95
LAMBDAS = tuple(j / (GRID + 1) for j in range(1, GRID + 1))
EPS = 1e-12  # a wealth exactly at 1/α rejects
BETTING_METHOD = (
    "two-sided diversified-Kelly betting e-process on the paired score differences scaled "
    f"to [-1, 1] ({GRID} constant bets each way; Waudby-Smith & Ramdas 2024), threshold "
    "Ville's 1/alpha: valid for any tie rate and any within-pair dependence"
)


def _up_down(logs_up: Sequence[float], logs_down: Sequence[float]) -> tuple[float, float]:
    """The "+" and "−" halves of K (each already divided by 2G)."""
    g = 2 * len(LAMBDAS)
    return sum(math.exp(v) for v in logs_up) / g, sum(math.exp(v) for v in logs_down) / g


def _reach(logs_up: Sequence[float], logs_down: Sequence[float], r: int) -> float:
    """An upper bound on K after r more pairs: each half at its best completion."""
    g = 2 * len(LAMBDAS)
    lift = [r * math.log1p(lam) for lam in LAMBDAS]
    return (
        sum(math.exp(v + d) for v, d in zip(logs_up, lift)) / g
        + sum(math.exp(v + d) for v, d in zip(logs_down, lift)) / g
    )


def run_betting(xs: Sequence[float], n_max: int, alpha: float, futility: bool = True) -> Look:
    """Replay the rule over the pairs' scaled differences (each in [−1, 1]) in completion
    order: the first look at which K ≥ 1/α (decided), or futility, or n_max; else the last
    `continue`. The statistic is K, the boundary 1/α, the p-value min(1, 1/max K)."""
    bound = 1.0 / alpha
    up = [0.0] * len(LAMBDAS)
    down = [0.0] * len(LAMBDAS)
    k_max = 1.0
    look = Look("continue", 0, 0, 1.0, bound)
    for i, x in enumerate(xs[:n_max], start=1):
        x = min(1.0, max(-1.0, float(x)))
        up = [v + math.log1p(lam * x) for v, lam in zip(up, LAMBDAS)]
        down = [v + math.log1p(-lam * x) for v, lam in zip(down, LAMBDAS)]
        k_up, k_down = _up_down(up, down)
        k = k_up + k_down
        k_max = max(k_max, k)
        p = min(1.0, 1.0 / k_max)
        if k >= bound - EPS:
            return Look("decided", i, 1 if k_up >= k_down else -1, k, bound, p)
        if i >= n_max:
            return Look("n_max", i, 0, k, bound, p)
        if futility and _reach(up, down, n_max - i) < bound - EPS:
            return Look("futile", i, 0, k, bound, p)
        look = Look("continue", i, 0, k, bound)
    return look


def scaled_difference(baseline: float, compared: float, top: float) -> float:
    """X = (compared − baseline) / top, the pair's difference on [−1, 1]."""
    return (compared - baseline) / top if top > 0 else 0.0


# ------------------------------------------------------------ vectorised (simulation)


def simulate_betting(x: Any, alpha: float, futility: bool = True) -> tuple[Any, Any, Any]:
    """(rejected, pairs taken, direction claimed: +1, −1 or 0) per row of `x` (reps × n_max scaled differences), exactly as
    `run_betting` decides each row."""
    import numpy as np

    x = np.clip(np.asarray(x, float), -1.0, 1.0)
    reps, n_max = x.shape
    lam = np.asarray(LAMBDAS)
    bound = 1.0 / alpha - EPS
    g = 2 * len(LAMBDAS)
    k_up = np.zeros((reps, n_max))
    k_down = np.zeros((reps, n_max))
    reach = np.zeros((reps, n_max))
    r = n_max - np.arange(1, n_max + 1)
    for lj in lam:
        lu = np.cumsum(np.log1p(lj * x), axis=1)
        ld = np.cumsum(np.log1p(-lj * x), axis=1)
        k_up += np.exp(lu) / g
        k_down += np.exp(ld) / g
        if futility:
            lift = r * math.log1p(lj)
            reach += (np.exp(lu + lift) + np.exp(ld + lift)) / g
    decided = (k_up + k_down) >= bound
    stopped = decided | (reach < bound) if futility else decided
    hit = stopped.any(axis=1)
    idx = np.where(hit, stopped.argmax(axis=1), n_max)
    rows = np.arange(reps)
    at = np.minimum(idx, n_max - 1)
    reject = (idx < n_max) & decided[rows, at]
    direction = np.where(k_up[rows, at] >= k_down[rows, at], 1, -1) * reject
    return reject, np.minimum(idx + 1, n_max), direction


# ------------------------------------------------------------ exact (laws on few values)


def exact_operating(
    values: Sequence[float],
    probs: Sequence[float],
    n_max: int,
    alpha: float = 0.05,
    futility: bool = True,
) -> tuple[float, float, float]:
    """(P(reject), P(reject "better"), E[pairs]) of the rule for iid pairs whose scaled
    difference takes `values` with `probs`, exactly: K is a function of how often each value
    was seen (constant bets: order does not matter), so the probability of each count vector
    is pushed one pair at a time and absorbed where the rule stops. The state space is the
    number of count vectors, C(n + v − 1, v − 1) for v values: small n or few values only."""
    vals = tuple(float(v) for v in values)
    pr = tuple(float(p) for p in probs)
    if len(vals) != len(pr) or abs(sum(pr) - 1) > 1e-9:
        raise ValueError("values and probs must match and the probs sum to 1")
    steps = _log_steps(vals)
    bound = 1.0 / alpha - EPS
    alive: dict[tuple[int, ...], float] = {(0,) * len(vals): 1.0}
    reject = better = pairs = 0.0
    for n in range(1, n_max + 1):
        nxt: dict[tuple[int, ...], float] = {}
        for counts, q in alive.items():
            for v, p in enumerate(pr):
                if p > 0:
                    key = counts[:v] + (counts[v] + 1,) + counts[v + 1 :]
                    nxt[key] = nxt.get(key, 0.0) + q * p
        alive = {}
        for counts, q in nxt.items():
            up, down = _logs(counts, steps)
            k_up, k_down = _up_down(up, down)
            if k_up + k_down >= bound:
                reject += q
                better += q if k_up >= k_down else 0.0
                pairs += n * q
            elif n < n_max and not (futility and _reach(up, down, n_max - n) < bound):
                alive[counts] = q
            else:
                pairs += n * q
    return reject, better, pairs


@lru_cache(maxsize=64)
def _log_steps(vals: tuple[float, ...]) -> tuple[tuple[tuple[float, ...], ...], ...]:
    """Per value: (log(1 + λ_j x) for every j, log(1 − λ_j x) for every j)."""
    return tuple(
        (
            tuple(math.log1p(lam * x) for lam in LAMBDAS),
            tuple(math.log1p(-lam * x) for lam in LAMBDAS),
        )
        for x in vals
    )


def _logs(counts: tuple[int, ...], steps: Any) -> tuple[list[float], list[float]]:
    up = [0.0] * len(LAMBDAS)
    down = [0.0] * len(LAMBDAS)
    for c, (su, sd) in zip(counts, steps):
        if c:
            up = [u + c * s for u, s in zip(up, su)]
            down = [d + c * s for d, s in zip(down, sd)]
    return up, down


EXACT_STATES = 60_000  # count vectors summed over the pairs: beyond, simulate


def difference_law(joint: Any) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """The law of X = (compared − baseline) / top of a pair law indexed [baseline,
    compared] over scores 0..top (a 2×2 binary law: top 1)."""
    import numpy as np

    j = np.asarray(joint, float)
    b, c = np.indices(j.shape)
    top = max(1, int(j.shape[1]) - 1)
    diff = np.asarray(c - b)
    ks = sorted({int(k) for k in np.unique(diff[j > 0])})
    probs = tuple(float(j[diff == k].sum() / j.sum()) for k in ks)
    return tuple(k / top for k in ks), probs


def exact_feasible(values: int, n_max: int) -> bool:
    """Whether `exact_operating` over `values` distinct differences stays within
    EXACT_STATES count vectors summed over the pairs (math.comb(n + v - 1, v - 1) each)."""
    total = 0
    for n in range(1, n_max + 1):
        total += math.comb(n + values - 1, values - 1)
        if total > EXACT_STATES:
            return False
    return True
