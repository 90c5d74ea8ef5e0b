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
programming over the (W, L) grid.

**Calibrated at the worst case the design allows, conditionally on discordance.** Under H0
the two outcomes of a pair are exchangeable, so given which pairs were discordant the sign of
each discordant pair is a fair coin, whatever the discordance rate d — independent outcomes
give d = 2p(1 − p) ≤ 1/2, but outcomes negatively associated within a pair (the policies fail
on different initial conditions) give d up to 1, and the sign of a ring-score difference is
discordant whenever the rings differ (d = 1 − Σp_k², 5/6 for uniform rings). With D ≤ n_max
discordant pairs the crossing probability is that of a D-step fair walk, which grows with D,
so the threshold is calibrated at D = n_max (d = 1, `MAX_DISCORDANCE`): the size is at most α
for every d, every within-pair dependence and every tie rate, binary, staged (overall
success) and ring-scored cells alike. c ≈ 9.1 for n_max = 10, 9.3 for 20 and 10.3 for 50 at
α = 0.05, still below Ville's 20. (Calibrated at d = 1/2, as before, the size was 0.102 at
n_max 10 and 0.074 at 20 when d = 1.) It is two-sided: E grows whichever policy is better.
The decision's p-value is the same calibrated null probability (of an E as large as the
largest seen, by n_max), so p ≤ α exactly when the rule decided; Ville's min(1, 1/E) is
quoted only where the rule decides at Ville's 1/α (above the exact range), never beside a
calibrated decision it would contradict.

**group-sequential** — Lan & DeMets (1983) alpha spending (O'Brien–Fleming-type
2 − 2Φ(z_{α/2}/√t) or Pocock-type α·ln(1 + (e − 1)t)) over the planned looks, on the paired
sign statistic S = W − L of the discordant pairs (McNemar's score z = S/√(W + L) is
reported), with exact boundaries conditional on the discordant counts at the looks
(`stats.sign_sequential`): size at most α for any within-pair dependence, no normal
approximation, any number of looks. At a stop the p-value uses the stage-wise ordering and
the interval is the repeated confidence interval (Jennison & Turnbull 2000, ch. 9), which
takes the Lan–DeMets normal boundaries (`gs_boundaries`) of the same spending
(`stats.repeated_ci`: the paired score test inverted exactly at each look's level).
The O'Brien–Fleming spending is applied to the two-sided α, 2 − 2Φ(z_{α/2}/√t) (boundaries
2.772, 1.979 at looks 0.5, 1 for α = 0.05: 0.0056 spent at the first look), not the α/2 per
side of gsDesign and rpact's symmetric designs (2.963, 1.969: 0.0015 a side, 0.0031 in
all); both are valid, this one spends more early (`OBF_CONVENTION`, in the method text).

Both rules stop for futility when even every remaining pair going one way cannot reach the
boundary by `n_max` (this only removes non-rejecting paths, so α still holds); the
group-sequential rule judges the later looks against the fixed-sample sign test at their
cumulative α, a lower bound of its exact boundaries (`sign_sequential.fixed_bound`).

**Exact range.** The anytime calibration is a dynamic programme over the (W, L) grid, O(n_max²)
memory and O(n_max³) time per candidate threshold, so it runs for n_max up to
`ANYTIME_EXACT_MAX` (200) pairs; above, the threshold is Ville's 1/α and the p-value
min(1, 1/E) — valid at every n, conservative, no grid. The normal boundaries the repeated
interval uses integrate the joint normal of the looks (scipy's quasi-Monte-Carlo) for up to
`GS_EXACT_LOOKS` (5) looks; with more, each look's is the normal quantile of its own
spending increment (Bonferroni over the looks, a little conservative).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

from evo0_eval.stats.repeated_ci import look_ci

ANYTIME, GROUP_SEQUENTIAL, NONE = "anytime", "group-sequential", "none"
ANYTIME_METHOD = (
    "Beta(1,1)-mixture e-value on discordant pairs, threshold calibrated exactly for n_max "
    "at the worst-case discordance d = 1 (conditional sign rule: valid for any within-pair "
    "dependence and tie rate; mixture martingale; Ramdas et al. 2023)"
)
GS_METHOD = (
    "Lan-DeMets {spending} alpha spending, paired sign (McNemar score) statistic on the "
    "discordant pairs, exact boundaries conditional on the discordant counts"
)
LOG2 = math.log(2)
EPS = 1e-9  # log-space ties: a state exactly at the threshold rejects
MAX_DISCORDANCE = 1.0  # the calibration's P(discordant pair): the worst case any design allows
ANYTIME_EXACT_MAX = 200  # pairs: beyond, Ville's threshold (see the module doc)
GS_EXACT_LOOKS = 5  # looks: beyond, Bonferroni boundaries on the spending increments
VILLE_METHOD = (
    "Beta(1,1)-mixture e-value on discordant pairs, threshold Ville's 1/alpha "
    f"(n_max above {ANYTIME_EXACT_MAX}: valid at any n, conservative)"
)


def anytime_method(n_max: int) -> str:
    """How the anytime rule of a unit with `n_max` pairs is calibrated (the report says it)."""
    return ANYTIME_METHOD if n_max <= ANYTIME_EXACT_MAX else VILLE_METHOD


OBF_CONVENTION = (
    "; O'Brien-Fleming spending of the two-sided alpha, 2 - 2 Phi(z_(alpha/2) / sqrt(t)) "
    "(alpha 0.05, looks 0.5, 1: normal boundaries 2.772, 1.979, first look spends 0.0056), "
    "not gsDesign/rpact's alpha/2 per side (2.963, 1.969; 0.0015 a side)"
)


def gs_method(spending: str, looks: int) -> str:
    """How the group-sequential boundaries are computed (exact for any number of `looks`);
    O'Brien-Fleming names its spending convention, which differs from gsDesign's."""
    return GS_METHOD.format(spending=spending) + (
        OBF_CONVENTION if spending == "obrien-fleming" else ""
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


def _crossing_probability(log_c: float, n_max: int, discordance: float = MAX_DISCORDANCE) -> float:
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


def crossing_size(threshold: float, n_max: int, discordance: float = MAX_DISCORDANCE) -> float:
    """P_H0(E ≥ threshold by n_max) when each pair is discordant with probability
    `discordance` (no futility): the size of a threshold at that discordance."""
    return _crossing_probability(math.log(threshold), n_max, discordance)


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
    """The sequential p-value: P_H0(sup E over n_max pairs ≥ the largest E seen) at the
    calibration's worst case d = 1; it is ≤ α exactly when the calibrated rule decided."""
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


def ville_p(e: float, n_max: int) -> float | None:
    """Ville's min(1, 1/E), only where the rule decides at Ville's 1/α (n_max above the exact
    range; it is then the decision's p). Beside a calibrated threshold c < 1/α it would say
    p > α for a decided cell, so it is not given there: the calibrated p is the one shown."""
    if n_max <= ANYTIME_EXACT_MAX:
        return None
    return min(1.0, 1.0 / e) if e > 0 else 1.0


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


def look_pairs(looks: tuple[float, ...], n_max: int) -> tuple[int, ...]:
    """The pair counts at which the planned looks fall (the last one is n_max)."""
    out = sorted({max(1, min(n_max, math.ceil(f * n_max - 1e-9))) for f in looks} | {n_max})
    return tuple(out)


def run_group_sequential(
    pairs: list[tuple[int, int]],
    n_max: int,
    alpha: float,
    looks: tuple[float, ...],
    spending: str,
    futility: bool = True,
    signs: list[int] | None = None,
) -> Look:
    """Replay the group-sequential rule over the pair sequence ((baseline, compared)
    successes, 0/1 each; `signs` overrides their sign, e.g. a ring difference's): looks at
    `look_pairs`, stop at the first crossing of the exact conditional boundary on |W - L|
    (`sign_sequential`) or futility. The statistic and boundary are on McNemar's z scale."""
    from evo0_eval.stats import sign_sequential as ss

    at = look_pairs(looks, n_max)
    spend = tuple(spent(n / n_max, alpha, spending) for n in at)
    sign = signs if signs is not None else [int(c > b) - int(c < b) for b, c in pairs]
    xb = xc = w = l = 0
    seen: list[int] = []
    look = Look("continue", 0, 0, 0.0, math.inf)
    for i, ((b, c), sg) in enumerate(zip(pairs[:n_max], sign), start=1):
        xb, xc, w, l = xb + int(b), xc + int(c), w + (sg > 0), l + (sg < 0)
        if i not in at:
            continue
        k = len(seen)
        seen.append(w + l)
        at_k = ss.node(tuple(seen), spend[: k + 1])
        s, d = abs(w - l), w + l
        bound = at_k.bounds[-1] / math.sqrt(d) if d and math.isfinite(at_k.bounds[-1]) else math.inf
        if s >= at_k.bounds[-1]:
            state = "decided"
        elif i >= n_max:
            state = "n_max"
        elif futility and ss.futile(s, d, i, at[k + 1 :], spend[k + 1 :]):
            state = "futile"
        else:
            look = Look("continue", i, 0, ss.z(w, l), bound)
            continue
        direction = ((w > l) - (w < l)) if state == "decided" else 0
        ci_bound = gs_boundaries(tuple(n / n_max for n in at), alpha, spending)[k]
        return Look(
            state,
            i,
            direction,
            ss.z(w, l),
            bound,
            ss.p_value(at_k, s),
            look_ci(pairs[:i], ci_bound),
        )
    return replace(look, pairs=min(len(pairs), n_max))
