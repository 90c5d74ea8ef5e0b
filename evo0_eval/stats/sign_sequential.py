"""Exact boundaries of the paired group-sequential rule: a McNemar-type sign statistic on the
discordant pairs, calibrated conditionally on how many pairs were discordant at each look.

Why conditional: a two-proportion z treats the arms as independent, but the design pairs
them (both policies run from the same initial condition), and when the two outcomes of a
pair are negatively associated the unpaired variance is too small — the rule's size reached
0.12-0.18 at nominal 0.05. The paired statistic that does not depend on that association is
S = W - L over the D = W + L discordant pairs (W: only the compared policy succeeded, or its
ring score was higher; L: the reverse; ties and concordant pairs carry no sign). Under H0 the
two outcomes of a pair are exchangeable, so whatever the discordance rate, the within-pair
correlation or a ring score's tie rate, each discordant pair's sign is a fair coin given
which pairs were discordant (the conditional argument of McNemar's exact test).

Boundaries: with D_1 <= ... <= D_k discordant pairs at the looks so far, the W process is a
sum of independent Binomial(D_j - D_(j-1), 1/2) increments. At look k the boundary m_k on
|S_k| is the smallest attainable value with

    P_H0(|S_j| >= m_j at some look j <= k | D_1..D_k) <= alpha(t_k),

alpha(t) the Lan-DeMets spending at the planned information fraction t_k = pairs / n_max,
computed exactly by pushing the not-yet-crossed probability of each W through the looks
(Jennison & Turnbull 2000, ch. 12, exact calculations for discrete data). The unused alpha
of a discrete look carries to the next. Since the bound holds for every sequence D_1..D_K,
the rule's size is at most alpha under any within-pair dependence and any tie rate — no
normal approximation, any number of looks. Futility is non-binding (it only removes
non-rejecting paths), so alpha holds whether or not the lab stops for it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

FFT_ABOVE = 200_000  # convolution sizes (product of lengths) above which an FFT is used


@dataclass(frozen=True)
class Node:
    """The rule's exact null state after the looks of `discordant` (D at each look)."""

    discordant: tuple[int, ...]
    bounds: tuple[float, ...]  # |W - L| boundary per look; inf where no value can cross
    crossed: float  # P_H0(crossed at some look so far | D_1..D_k)
    earlier: float  # the same before this look
    alive: Any  # P_H0(W = w, never crossed), w = 0..D_k (read-only numpy array)
    before: Any  # the same before this look's crossing was removed (for the p-value)


ROOT_D: tuple[int, ...] = ()


def _root() -> Node:
    import numpy as np

    one = np.ones(1)
    one.flags.writeable = False
    return Node(ROOT_D, (), 0.0, 0.0, one, one)


def spread(alive: Any, steps: int, theta: float = 0.5) -> Any:
    """Add `steps` discordant pairs, each a win with probability theta, to a W distribution."""
    import numpy as np

    if steps == 0:
        return np.array(alive, float)
    pmf = _pmf(steps, theta)
    if len(alive) * len(pmf) > FFT_ABOVE:
        from scipy.signal import fftconvolve

        return np.clip(fftconvolve(alive, pmf), 0.0, None)
    return np.convolve(alive, pmf)


@lru_cache(maxsize=4096)
def _pmf(steps: int, theta: float) -> Any:
    """Binomial(steps, theta) probabilities (read-only; the same few steps recur)."""
    import numpy as np
    from scipy.stats import binom

    out = binom.pmf(np.arange(steps + 1), steps, theta)
    out.flags.writeable = False
    return out


def abs_s(d: int) -> Any:
    """|S| = |2W - D| for W = 0..D."""
    import numpy as np

    return np.abs(2 * np.arange(d + 1) - d)


def boundary(before: Any, d: int, crossed: float, spend: float) -> float:
    """The smallest attainable m >= 1 with crossed + P(|S| >= m, alive) <= spend (inf: none)."""
    import numpy as np

    if d == 0:
        return math.inf
    values = np.arange(d, 0, -2)  # attainable |S| >= 1, largest first
    mass = _mass(before, d)
    ok = crossed + np.cumsum(mass) <= spend
    if not ok[0]:
        return math.inf
    return float(values[int(np.argmin(ok)) - 1] if not ok.all() else values[-1])


def _mass(before: Any, d: int) -> Any:
    """P(|S| = v) for v = d, d-2, ... >= 1 without a loop over values."""

    hi = before[::-1][: (d + 1) // 2]  # W = d, d-1, ...: |S| = d, d-2, ...
    lo = before[: (d + 1) // 2]  # W = 0, 1, ...: the same |S|
    return hi + lo


def step(parent: Node, d: int, spend: float) -> Node:
    """The node one look later, with `d` discordant pairs in all and `spend` spent by it."""
    prev = parent.discordant[-1] if parent.discordant else 0
    if d < prev:
        raise ValueError("discordant counts cannot decrease between looks")
    before = spread(parent.alive, d - prev)
    m = boundary(before, d, parent.crossed, spend)
    hit = abs_s(d) >= m
    alive = before.copy()
    crossed = parent.crossed + float(alive[hit].sum())
    alive[hit] = 0.0
    alive.flags.writeable = False
    before.flags.writeable = False
    return Node(
        (*parent.discordant, d), (*parent.bounds, m), crossed, parent.crossed, alive, before
    )


@lru_cache(maxsize=512)
def node(discordant: tuple[int, ...], spend: tuple[float, ...]) -> Node:
    """The null state after the looks of `discordant` (cached: a campaign's replay asks for
    the same prefixes after every outcome)."""
    if not discordant:
        return _root()
    return step(node(discordant[:-1], spend[:-1]), discordant[-1], spend[len(discordant) - 1])


def p_value(at: Node, s: int) -> float:
    """Stage-wise p at the node's last look with observed |S| = s: the null probability of
    crossing at an earlier look, or of reaching |S| >= s at this one without having crossed."""
    d = at.discordant[-1]
    if s <= 0:
        return 1.0
    return min(1.0, at.earlier + float(at.before[abs_s(d) >= s].sum()))


@lru_cache(maxsize=65_536)
def fixed_bound(d: int, alpha: float) -> float:
    """The fixed-sample sign test's critical |S| at D = d and level alpha: a lower bound of
    any sequential boundary that has spent alpha by that look (every path with |S_j| >= m
    either crossed before or is counted at j), so futility can be judged without the future
    looks' exact states."""
    from scipy.stats import binom

    if d == 0:
        return math.inf
    k = int(binom.isf(alpha / 2, d, 0.5))  # near the answer: start a few values below
    first = max(d % 2 or 2, 2 * k - d - 6)
    for m in range(first - (first - d) % 2, d + 1, 2):
        if m >= 1 and 2 * float(binom.sf((d + m) // 2 - 1, d, 0.5)) <= alpha:
            return float(m)
    return math.inf


def futile(s: int, d: int, pairs: int, later: tuple[int, ...], spend: tuple[float, ...]) -> bool:
    """True when, even if every remaining pair were discordant in the leader's direction, no
    later look could reach its boundary (judged against `fixed_bound`, below every boundary)."""
    for m, a in zip(later, spend):
        r = m - pairs
        if s + r >= fixed_bound(d + r, a):
            return False
    return True


def z(w: int, l: int) -> float:
    """McNemar's score z of the discordant pairs (0 with none)."""
    return 0.0 if w + l == 0 else (w - l) / math.sqrt(w + l)
