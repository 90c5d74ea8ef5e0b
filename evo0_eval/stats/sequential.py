"""Sequential stopping rules whose error rates hold at whatever pair the lab stops.

Re-running a fixed-n test after every pair inflates the false-positive rate (11-22 % at
n = 20), so a cell may only stop on one of these two rules, declared before trial 1:

**anytime** — a Beta(1,1)-mixture e-value on the discordant pairs of the paired design.
Under H0 (both policies equally good on the same initial condition) each discordant pair is
a fair coin: W = pairs only the compared policy won, L = pairs only the baseline won, and

    E = 2^(W+L) · W! · L! / (W+L+1)!

(the Beta(1,1) mixture of the likelihood ratios θ^W (1-θ)^L / 2^-(W+L)) is a nonnegative
martingale with mean 1, so Ville's inequality bounds P(sup E ≥ 1/α) ≤ α at *every* stopping
time (mixture martingales; Ramdas, Grünwald, Vovk & Shafer 2023, "Game-theoretic statistics
and safe anytime-valid inference", Statistical Science 38(4); Robbins 1970). Because a cell
has at most `n_max` pairs, the threshold is calibrated *exactly* instead: the smallest
attainable value c with P_H0(E ≥ c after some pair ≤ n_max) ≤ α, found by dynamic
programming over the pair process (W, L) in which a pair is discordant with probability d
and a discordant pair is a fair coin. The crossing probability grows with d, and under H0
with the two outcomes of a pair independent, d = 2p(1 − p) ≤ 1/2 (positive association,
which a shared initial condition induces, only lowers it), so d = 1/2 is the worst case:
c ≈ 5.7 for n_max = 20 and ≈ 9.3 for 50 at α = 0.05, well below Ville's 20. (If one policy
could succeed exactly where the other fails, d could reach 1; the rule then stays valid at
Ville's 1/α, which the report prints beside it as min(1, 1/E).) It is two-sided: E grows
whichever policy is better.
Ring-scored cells use the same rule on the sign of the paired ring difference.

**group-sequential** — Lan & DeMets (1983) alpha spending (O'Brien–Fleming-type
2 − 2Φ(z_{α/2}/√t) or Pocock-type α·ln(1 + (e − 1)t)) over the planned looks; the
two-sided boundaries are solved for the information fractions actually observed, with the
joint law of the score statistics (corr √(t_j/t_k)) from scipy's multivariate normal. The
statistic is the two-proportion score z (half-count continuity correction). At a stop the p-value uses the stage-wise ordering
and the interval is the repeated confidence interval (Jennison & Turnbull 2000, ch. 9).

Both rules stop for futility when even every remaining pair going one way cannot reach the
boundary by `n_max` (this only removes non-rejecting paths, so α still holds).

**Exact range.** The anytime calibration is a dynamic programme over the (W, L) grid, O(n_max²)
memory and O(n_max³) time per candidate threshold, so it runs for n_max up to
`ANYTIME_EXACT_MAX` (200) pairs; above, the threshold is Ville's 1/α and the p-value
min(1, 1/E) — valid at every n, conservative, no grid. The group-sequential boundaries
integrate the joint normal of the looks (scipy's quasi-Monte-Carlo, whose cost grows fast with
the number of looks) for up to `GS_EXACT_LOOKS` (5) looks; with more, each look's boundary is
the normal quantile of its own spending increment (Bonferroni over the looks: the rule's size
stays at most α, a little conservative) and the stage-wise p-value is bounded the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

ANYTIME, GROUP_SEQUENTIAL, NONE = "anytime", "group-sequential", "none"
ANYTIME_METHOD = (
    "Beta(1,1)-mixture e-value on discordant pairs, threshold calibrated exactly "
    "for n_max (mixture martingale, Ville's inequality; Ramdas et al. 2023)"
)
GS_METHOD = "Lan-DeMets {spending} alpha spending, two-proportion score statistic"
LOG2 = math.log(2)
EPS = 1e-9  # log-space ties: a state exactly at the threshold rejects
CONTINUITY = 0.5  # counts subtracted from |x_comp - x_base| in the score z
MAX_DISCORDANCE = 0.5  # P(discordant pair) under H0 when outcomes within a pair are independent
ANYTIME_EXACT_MAX = 200  # pairs: beyond, Ville's threshold (see the module doc)
GS_EXACT_LOOKS = 5  # looks: beyond, Bonferroni boundaries on the spending increments
VILLE_METHOD = (
    "Beta(1,1)-mixture e-value on discordant pairs, threshold Ville's 1/alpha "
    f"(n_max above {ANYTIME_EXACT_MAX}: valid at any n, conservative)"
)
GS_BONFERRONI = "; more than {looks} looks: Bonferroni boundaries on the spending increments"


def anytime_method(n_max: int) -> str:
    """How the anytime rule of a unit with `n_max` pairs is calibrated (the report says it)."""
    return ANYTIME_METHOD if n_max <= ANYTIME_EXACT_MAX else VILLE_METHOD


def gs_method(spending: str, looks: int) -> str:
    """How the group-sequential boundaries of `looks` looks are computed."""
    return GS_METHOD.format(spending=spending) + (
        GS_BONFERRONI.format(looks=GS_EXACT_LOOKS) if looks > GS_EXACT_LOOKS else ""
    )


def log_e_value(w: Any, l: Any) -> Any:
    """log E for W wins and L losses among the discordant pairs (numpy arrays or ints)."""
    import numpy as np
    from scipy.special import gammaln

    w, l = np.asarray(w, float), np.asarray(l, float)
    return (w + l) * math.log(2) + gammaln(w + 1) + gammaln(l + 1) - gammaln(w + l + 2)


def _log_e(w: int, l: int) -> float:
    """Scalar log E (math.lgamma): the replay evaluates it at every pair, numpy is too slow."""
    return (w + l) * LOG2 + math.lgamma(w + 1) + math.lgamma(l + 1) - math.lgamma(w + l + 2)


def _crossing_probability(log_c: float, n_max: int, discordance: float = 0.5) -> float:
    """P_H0(log E ≥ log_c after some pair ≤ n_max): each pair is discordant with probability
    `discordance`, a discordant pair a fair coin. Mass that has not crossed is pushed one pair
    at a time over the (W, L) grid; crossed mass is absorbed."""
    import numpy as np

    grid = log_e_grid(n_max)
    crossed = grid >= log_c - EPS
    alive = np.zeros((n_max + 1, n_max + 1))
    alive[0, 0] = 1.0
    hit, half = 0.0, discordance / 2
    for _ in range(n_max):
        nxt = alive * (1 - discordance)
        nxt[1:, :] += alive[:-1, :] * half
        nxt[:, 1:] += alive[:, :-1] * half
        hit += float(nxt[crossed].sum())
        nxt[crossed] = 0.0
        alive = nxt
    return hit


@lru_cache(maxsize=64)
def log_e_grid(n_max: int) -> Any:
    import numpy as np

    w, l = np.meshgrid(np.arange(n_max + 1), np.arange(n_max + 1), indexing="ij")
    grid = log_e_value(w, l)
    grid[w + l > n_max] = -np.inf
    grid.flags.writeable = False
    return grid


@lru_cache(maxsize=256)
def anytime_threshold(n_max: int, alpha: float, discordance: float = MAX_DISCORDANCE) -> float:
    """The smallest attainable e-value c whose crossing probability within n_max pairs is at
    most alpha (inf when no state of n_max pairs can reach it); Ville's 1/alpha above the
    exact range."""
    import numpy as np

    if n_max > ANYTIME_EXACT_MAX:
        return 1.0 / alpha

    values = np.unique(np.round(log_e_grid(n_max), 12))
    values = values[np.isfinite(values) & (values > 0)]
    lo, hi = 0, len(values)  # first index whose crossing probability is <= alpha
    while lo < hi:
        mid = (lo + hi) // 2
        if _crossing_probability(float(values[mid]), n_max, discordance) <= alpha:
            hi = mid
        else:
            lo = mid + 1
    return math.inf if lo == len(values) else float(math.exp(values[lo]))


def anytime_p_value(e_max: float, n_max: int) -> float:
    """The sequential p-value: P_H0(sup E over n_max pairs ≥ the largest E seen); it is ≤ α
    exactly when the calibrated rule decided. min(1, 1/E) (Ville) is reported beside it."""
    if e_max <= 1:
        return 1.0
    if n_max > ANYTIME_EXACT_MAX:
        return min(1.0, 1.0 / e_max)  # Ville's bound (see the module doc)
    return _p_cached(round(math.log(e_max), 10), n_max)


@lru_cache(maxsize=4096)
def _p_cached(log_e: float, n_max: int) -> float:
    """E takes few distinct values for a given n_max, and every replay of a stopped cell
    asks again: one dynamic programme per value."""
    return min(1.0, _crossing_probability(log_e, n_max, MAX_DISCORDANCE))


@dataclass(frozen=True)
class Look:
    """The rule's answer after `pairs` pairs: continue, decided, futile or n_max."""

    state: str  # "continue" | "decided" | "futile" | "n_max"
    pairs: int
    direction: int = 0  # +1 compared policy better, -1 worse, 0 none
    statistic: float = 0.0  # E (anytime) or z (group-sequential)
    boundary: float = 0.0
    p_value: float | None = None
    ci: tuple[float, float] | None = None

    @property
    def stopped(self) -> bool:
        return self.state != "continue"


def anytime_look(
    wins: int,
    losses: int,
    pairs: int,
    n_max: int,
    alpha: float,
    e_max: float = 1.0,
    futility: bool = True,
) -> Look:
    """Evaluate the anytime rule after `pairs` pairs holding `wins`/`losses` discordant ones.
    `e_max` is the largest E seen before (for the p-value of a path that ends unresolved)."""
    wins, losses = int(wins), int(losses)
    c = anytime_threshold(n_max, alpha)
    log_e = _log_e(wins, losses)
    e = math.exp(log_e)
    direction = (wins > losses) - (wins < losses)
    if log_e >= math.log(c) - EPS:
        return Look("decided", pairs, direction, e, c, anytime_p_value(e, n_max))
    if pairs >= n_max:
        return Look("n_max", pairs, 0, e, c, anytime_p_value(max(e, e_max), n_max))
    r = n_max - pairs
    if not futility:
        return Look("continue", pairs, 0, e, c)
    best = max(_log_e(wins + r, losses), _log_e(wins, losses + r))
    if best < math.log(c) - EPS:
        return Look("futile", pairs, 0, e, c, anytime_p_value(max(e, e_max), n_max))
    return Look("continue", pairs, 0, e, c)


def run_anytime(signs: list[int], n_max: int, alpha: float, futility: bool = True) -> Look:
    """Replay the rule over the pair sequence (+1 win, -1 loss, 0 tie) and return the first
    stopping look, or the last `continue`: the decision is a function of the stored pairs."""
    w = l = 0
    e_max = 1.0
    look = Look("continue", 0, 0, 1.0, anytime_threshold(n_max, alpha))
    for i, s in enumerate(signs[:n_max], start=1):
        w += int(s > 0)
        l += int(s < 0)
        look = anytime_look(w, l, i, n_max, alpha, e_max, futility)
        e_max = max(e_max, look.statistic)
        if look.stopped:
            return look
    return look


# ---------------------------------------------------------------- group-sequential


def spent(t: float, alpha: float, spending: str) -> float:
    """Lan-DeMets cumulative alpha spent at information fraction t (two-sided)."""
    from scipy.stats import norm

    t = min(max(t, 0.0), 1.0)
    if t <= 0:
        return 0.0
    if spending == "pocock":
        return alpha * math.log(1 + (math.e - 1) * t)
    return float(2 - 2 * norm.cdf(norm.isf(alpha / 2) / math.sqrt(t)))


def _inside(bounds: tuple[float, ...], fracs: tuple[float, ...]) -> float:
    """P(|Z_j| < c_j for every look j) for the canonical joint normal of score statistics."""
    import numpy as np
    from scipy.stats import multivariate_normal, norm

    k = len(bounds)
    if k == 1:
        return float(norm.cdf(bounds[0]) - norm.cdf(-bounds[0]))
    t = np.asarray(fracs)
    cov = np.sqrt(np.minimum.outer(t, t) / np.maximum.outer(t, t))
    b = np.asarray(bounds)
    mvn = multivariate_normal(mean=np.zeros(k), cov=cov, allow_singular=True)
    return float(mvn.cdf(b, lower_limit=-b, rng=np.random.default_rng(12345)))


@lru_cache(maxsize=512)
def gs_boundaries(fracs: tuple[float, ...], alpha: float, spending: str) -> tuple[float, ...]:
    """Two-sided boundaries c_1..c_K for looks at information fractions `fracs` (the last
    spends everything up to t = 1 when it is the final look)."""
    from scipy.optimize import brentq

    if len(fracs) > GS_EXACT_LOOKS:
        return _bonferroni_boundaries(fracs, alpha, spending)
    bounds: list[float] = []
    prev_inside = 1.0
    for k, t in enumerate(fracs):
        target = spent(t, alpha, spending) - spent(fracs[k - 1] if k else 0.0, alpha, spending)
        if target <= 1e-12:
            bounds.append(math.inf)
            continue
        sub = fracs[: k + 1]

        def excess(c: float, sub: tuple[float, ...] = sub) -> float:
            return prev_inside - _inside((*bounds, c), sub) - target  # noqa: B023  solved within this iteration

        hi = 12.0
        c = hi if excess(hi) > 0 else brentq(excess, 0.0, hi, xtol=1e-6)
        bounds.append(float(c))
        prev_inside = _inside(tuple(bounds), sub)
    return tuple(bounds)


def _bonferroni_boundaries(
    fracs: tuple[float, ...], alpha: float, spending: str
) -> tuple[float, ...]:
    """Beyond the exact range: |Z_k| ≥ z at the look's own spending increment. P(any crossing)
    ≤ the sum of the increments = alpha, whatever the looks' correlation."""
    from scipy.stats import norm

    out, before = [], 0.0
    for t in fracs:
        now = spent(t, alpha, spending)
        step = now - before
        out.append(math.inf if step <= 1e-12 else float(norm.isf(step / 2)))
        before = now
    return tuple(out)


def score_z(x_base: int, x_comp: int, n: int) -> float:
    """Two-proportion score z (pooled variance) of compared − baseline at n per arm, with a
    half-count continuity correction: without it the rule's size reaches 6-7 % at n_max
    20-50 (measured, Pocock and O'Brien-Fleming alike); with it it stays below α."""
    if n <= 0:
        return 0.0
    p = (x_base + x_comp) / (2 * n)
    var = p * (1 - p) * 2 / n
    diff = max(abs(x_comp - x_base) - CONTINUITY, 0.0) * ((x_comp > x_base) - (x_comp < x_base))
    return 0.0 if var <= 0 else diff / n / math.sqrt(var)


def look_pairs(looks: tuple[float, ...], n_max: int) -> tuple[int, ...]:
    """The pair counts at which the planned looks fall (the last one is n_max)."""
    out = sorted({max(1, min(n_max, math.ceil(f * n_max - 1e-9))) for f in looks} | {n_max})
    return tuple(out)


def _gs_p_value(
    z: float,
    k: int,
    fracs: tuple[float, ...],
    bounds: tuple[float, ...],
    alpha: float,
    spending: str,
) -> float:
    """Stage-wise ordering p-value at look k (0-based) with observed |z| (beyond the exact
    range the Bonferroni bound: alpha spent before, plus this look's two-sided tail)."""
    before = spent(fracs[k - 1], alpha, spending) if k else 0.0
    if len(fracs) > GS_EXACT_LOOKS:
        from scipy.stats import norm

        return min(1.0, max(0.0, before + 2 * float(norm.sf(abs(z)))))
    if k == 0:
        inside_prev = 1.0
    else:
        inside_prev = _inside(bounds[:k], fracs[:k])
    tail = inside_prev - _inside((*bounds[:k], abs(z)), fracs[: k + 1])
    return min(1.0, max(0.0, before + tail))


def run_group_sequential(
    pairs: list[tuple[int, int]],
    n_max: int,
    alpha: float,
    looks: tuple[float, ...],
    spending: str,
    futility: bool = True,
) -> Look:
    """Replay the group-sequential rule over the pair sequence ((baseline, compared)
    successes, 0/1 each): looks at `look_pairs`, stop at the first crossing or futility."""
    at = look_pairs(looks, n_max)
    fracs = tuple(n / n_max for n in at)
    bounds = gs_boundaries(fracs, alpha, spending)
    xb = xc = 0
    look = Look("continue", 0, 0, 0.0, bounds[0])
    for i, (b, c) in enumerate(pairs[:n_max], start=1):
        xb, xc = xb + int(b), xc + int(c)
        if i not in at:
            continue
        k = at.index(i)
        z = score_z(xb, xc, i)
        if abs(z) >= bounds[k]:
            state = "decided"
        elif i >= n_max:
            state = "n_max"
        elif futility and _gs_futile(xb, xc, i, at[k + 1 :], bounds[k + 1 :]):
            state = "futile"
        else:
            look = Look("continue", i, 0, z, bounds[k + 1])
            continue
        direction = (1 if z > 0 else -1) if state == "decided" else 0
        return Look(
            state,
            i,
            direction,
            z,
            bounds[k],
            _gs_p_value(z, k, fracs, bounds, alpha, spending),
            _repeated_ci(xb, xc, i, bounds[k]),
        )
    return replace(look, pairs=min(len(pairs), n_max))


def _gs_futile(xb: int, xc: int, n: int, later: tuple[int, ...], bounds: tuple[float, ...]) -> bool:
    """True when no later look can be crossed even if every remaining pair goes one way."""
    for m, c in zip(later, bounds):
        r = m - n
        if abs(score_z(xb, xc + r, m)) >= c or abs(score_z(xb + r, xc, m)) >= c:
            return False
    return True


def _repeated_ci(xb: int, xc: int, n: int, c: float) -> tuple[float, float]:
    """Repeated confidence interval for the rate difference: diff ± c_k · SE (unpooled)."""
    pb, pc = xb / n, xc / n
    se = math.sqrt(max(pb * (1 - pb) + pc * (1 - pc), 1e-12) / n)
    half = c * se if math.isfinite(c) else 1.0
    d = pc - pb
    return (max(-1.0, d - half), min(1.0, d + half))
