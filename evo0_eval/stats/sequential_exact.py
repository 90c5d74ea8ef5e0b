"""Exact operating characteristics of the stopping rules for any joint law of a pair's two
scores: the laws themselves (binary outcomes with a within-pair correlation, ring scores
with a coupling), and the reject rate and mean pairs of each rule computed without Monte
Carlo noise — what `stats stopping` prints as `exact_*` and what the validity bench
tabulates.

Both rules read only the sign of each pair's score difference, so a pair's law enters
through two numbers: pw = P(compared scores higher), pl = P(baseline higher). The anytime
rule is a dynamic programme over (W, L); the group-sequential rule enumerates the discordant
counts at the looks (each increment Binomial(pairs, pw + pl), independent pairs) and pushes
W through each sequence with the rule's own boundaries (`sign_sequential`).
"""

from __future__ import annotations

import math
from typing import Any

from evo0_eval.stats import sequential as sq
from evo0_eval.stats import sign_sequential as ss

MAX_PATHS = 70_000  # discordant-count sequences the group-sequential enumeration visits


def rho_range(p1: float, p2: float) -> tuple[float, float]:
    """The within-pair correlations two binary outcomes with rates p1, p2 can have (the
    Fréchet bounds on P(both succeed)); (0, 0) when a rate is 0 or 1 (no correlation)."""
    s = math.sqrt(p1 * (1 - p1) * p2 * (1 - p2))
    if s == 0:
        return 0.0, 0.0
    lo = (max(0.0, p1 + p2 - 1) - p1 * p2) / s
    hi = (min(p1, p2) - p1 * p2) / s
    return lo, hi


def binary_joint(p1: float, p2: float, rho: float = 0.0) -> Any:
    """2×2 law of (baseline, compared) outcomes with rates p1, p2 and correlation rho
    (ValueError outside `rho_range`)."""
    import numpy as np

    lo, hi = rho_range(p1, p2)
    if not lo - 1e-12 <= rho <= hi + 1e-12:
        raise ValueError(
            f"a within-pair correlation of {rho:g} is impossible with rates {p1:g} and {p2:g}"
            f" (feasible: {lo:.4g} to {hi:.4g})"
        )
    both = p1 * p2 + rho * math.sqrt(p1 * (1 - p1) * p2 * (1 - p2))
    both = min(max(both, max(0.0, p1 + p2 - 1)), min(p1, p2))
    j = np.array([[1 - p1 - p2 + both, p2 - both], [p1 - both, both]])
    return np.clip(j, 0.0, None)


def ring_joint(base: Any, comp: Any | None = None, rho: float = 0.0) -> Any:
    """Law of (baseline ring, compared ring) with marginals `base` and `comp` (default: the
    same): a mixture with weight |rho| of the comonotone (rho > 0: both from one uniform) or
    antitone (rho < 0: the second from its mirror) coupling and 1 - |rho| of independence.
    With one marginal and rho >= 0 the Pearson correlation is rho; rho = -1 is the most
    discordant law those marginals allow (the sign rule's worst case)."""
    import numpy as np

    pb = np.asarray(base, float)
    pc = pb if comp is None else np.asarray(comp, float)
    indep = np.outer(pb, pc)
    if rho == 0:
        return indep
    fb, fc = np.concatenate([[0], np.cumsum(pb)]), np.concatenate([[0], np.cumsum(pc)])
    lo_b, hi_b = fb[:-1, None], fb[1:, None]
    lo_c, hi_c = (fc[:-1], fc[1:]) if rho > 0 else (1 - fc[1:], 1 - fc[:-1])
    coupled = np.clip(np.minimum(hi_b, hi_c[None]) - np.maximum(lo_b, lo_c[None]), 0, None)
    return (1 - abs(rho)) * indep + abs(rho) * coupled


def win_loss(joint: Any) -> tuple[float, float]:
    """(P(compared higher), P(baseline higher)) of a pair law indexed [baseline, compared]."""
    import numpy as np

    j = np.asarray(joint, float)
    b, c = np.indices(j.shape)
    return float(j[c > b].sum()), float(j[c < b].sum())


def anytime_exact(
    p1: float,
    p2: float,
    n_max: int,
    alpha: float = 0.05,
    futility: bool = True,
    *,
    rho: float = 0.0,
    joint: Any | None = None,
) -> tuple[float, float]:
    """(reject rate, mean pairs) of the anytime rule computed exactly, by pushing the
    probability of each (W, L) state one pair at a time: the Monte Carlo's answer without its
    noise. The pair law is `joint` if given, else binary rates p1, p2 with correlation rho.
    Within the exact range only (n_max up to `sequential.ANYTIME_EXACT_MAX`): O(n_max³)."""
    import numpy as np

    if n_max > sq.ANYTIME_EXACT_MAX:
        raise ValueError(f"exact only up to {sq.ANYTIME_EXACT_MAX} pairs; simulate above")
    pw, pl = win_loss(binary_joint(p1, p2, rho) if joint is None else joint)
    grid = sq.log_e_grid(n_max)
    log_c = np.log(sq.anytime_threshold(n_max, alpha)) - sq.EPS
    w, l = np.meshgrid(np.arange(n_max + 1), np.arange(n_max + 1), indexing="ij")
    decided = grid >= log_c
    alive = np.zeros((n_max + 1, n_max + 1))
    alive[0, 0] = 1.0
    reject = pairs = 0.0
    for n in range(1, n_max + 1):
        nxt = alive * (1 - pw - pl)
        nxt[1:, :] += alive[:-1, :] * pw
        nxt[:, 1:] += alive[:, :-1] * pl
        stop = decided & (nxt > 0)
        reject += float(nxt[stop].sum())
        if futility and n < n_max:
            r = n_max - n
            ok = w + l <= n
            best = np.full(grid.shape, np.inf)
            best[ok] = np.maximum(
                grid[np.minimum(w + r, n_max), l], grid[w, np.minimum(l + r, n_max)]
            )[ok]
            stop |= ok & (best < log_c)
        pairs += n * float(nxt[stop].sum())
        nxt[stop] = 0.0
        alive = nxt
    return reject, pairs + n_max * float(alive.sum())


def gs_exact(
    pw: float,
    pl: float,
    n_max: int,
    *,
    alpha: float = 0.05,
    looks: tuple[float, ...] = (0.5, 1.0),
    spending: str = "obrien-fleming",
    futility: bool = True,
) -> tuple[float, float] | None:
    """(reject rate, mean pairs) of the group-sequential rule, exact, for independent pairs
    with P(win) = pw and P(loss) = pl; None when the looks have more than MAX_PATHS
    sequences of discordant counts to enumerate."""
    import numpy as np
    from scipy.stats import binom

    at = sq.look_pairs(tuple(looks), n_max)
    spend = tuple(sq.spent(n / n_max, alpha, spending) for n in at)
    steps = np.diff([0, *at])
    if math.prod(int(s) + 1 for s in steps) > MAX_PATHS:
        return None
    d = pw + pl
    theta = pw / d if d > 0 else 0.5
    total = [0.0, 0.0]  # reject, pairs

    def walk(k: int, parent: ss.Node, prob: float, alive: Any) -> None:
        prev = parent.discordant[-1] if parent.discordant else 0
        for extra, q in enumerate(binom.pmf(np.arange(steps[k] + 1), steps[k], d)):
            if prob * q < 1e-15:
                continue
            here = ss.step(parent, prev + extra, spend[k])
            a = ss.spread(alive, extra, theta)
            s = ss.abs_s(prev + extra)
            hit = s >= here.bounds[-1]
            p = prob * q
            total[0] += p * float(a[hit].sum())
            total[1] += p * float(a[hit].sum()) * at[k]
            a[hit] = 0.0
            if k + 1 == len(at):
                total[1] += p * float(a.sum()) * n_max
                continue
            if futility:
                fut = np.array(
                    [ss.futile(int(v), prev + extra, at[k], at[k + 1 :], spend[k + 1 :]) for v in s]
                )
                total[1] += p * float(a[fut].sum()) * at[k]
                a[fut] = 0.0
            walk(k + 1, here, p, a)

    walk(0, ss.node((), ()), 1.0, np.ones(1))
    return float(total[0]), float(total[1])


def gs_worst_case(
    n_max: int, alpha: float, looks: tuple[float, ...], spending: str
) -> tuple[float, tuple[int, ...]] | None:
    """The largest conditional size of the group-sequential rule over every possible
    sequence of discordant counts at the looks (no futility, which only lowers it), and the
    sequence attaining it: the size under the least favourable law of any kind. None beyond
    MAX_PATHS sequences."""
    at = sq.look_pairs(tuple(looks), n_max)
    spend = tuple(sq.spent(n / n_max, alpha, spending) for n in at)
    steps = [b - a for a, b in zip((0, *at), at)]
    if math.prod(s + 1 for s in steps) > MAX_PATHS:
        return None
    best: tuple[float, tuple[int, ...]] = (0.0, ())

    def walk(k: int, parent: ss.Node) -> None:
        nonlocal best
        prev = parent.discordant[-1] if parent.discordant else 0
        for extra in range(steps[k] + 1):
            here = ss.step(parent, prev + extra, spend[k])
            if k + 1 == len(at):
                if here.crossed > best[0]:
                    best = (here.crossed, here.discordant)
            else:
                walk(k + 1, here)

    walk(0, ss.node((), ()))
    return best
