"""Deterministic curtailment of the fixed paired design: stop a cell as soon as no completion
of its remaining pairs can change the verdict of the fixed test at n_max pairs.

The fixed test is the exact two-sided sign test on the discordant pairs (McNemar's exact
test: W pairs only the compared policy won, L only the baseline won; p = min(1, 2 P(Bin(D,
1/2) >= max(W, L))), D = W + L), the same statistic the sequential rules use, valid for any
within-pair dependence. Curtailment changes neither size nor power: the verdict it reports
is, path by path, the verdict the full fixed design would have reached (Jennison & Turnbull
2000, sec. 10.2, deterministic curtailment); it only saves the pairs that could not matter.

Why the two corner completions suffice: for the upper tail, one more win lowers
P(Bin(D, 1/2) >= W) (P(Bin(D+1) >= W+1) = P(Bin(D) >= W+1) + P(Bin(D) = W)/2) and one more
loss raises it (P(Bin(D+1) >= W) >= P(Bin(D) >= W)); a tie leaves it. So among every
completion of r remaining pairs, "all losses" is the least favourable for rejecting in the
compared policy's favour, "all wins" the most favourable, and symmetrically for the other
tail. `tests/stats/test_curtail.py` checks this against every outcome sequence for small n.

Pure: imports nothing else of evo0_eval (scipy inside the functions).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

CURTAIL_METHOD = (
    "exact two-sided sign test on the discordant pairs at n_max (McNemar exact), "
    "deterministically curtailed: stops once no completion of the remaining pairs can "
    "change its verdict (size and power of the fixed design)"
)


@lru_cache(maxsize=65_536)
def sign_p(wins: int, losses: int) -> float:
    """Two-sided exact sign-test p of W wins and L losses (1 with no discordant pair)."""
    from scipy.stats import binom

    d = wins + losses
    if d == 0:
        return 1.0
    k = max(wins, losses)
    return min(1.0, 2.0 * float(binom.sf(k - 1, d, 0.5)))


def fixed_verdict(wins: int, losses: int, alpha: float) -> int:
    """+1 (compared better), -1 (worse) or 0 (not rejected) of the fixed sign test."""
    if wins == losses or sign_p(wins, losses) > alpha:
        return 0
    return 1 if wins > losses else -1


@dataclass(frozen=True)
class Curtailed:
    """The curtailed rule after `pairs` pairs: `state` is continue, decided (the fixed
    test will reject, in `direction`), futile (it cannot reject) or n_max (all pairs ran)."""

    state: str
    pairs: int
    direction: int
    p_value: float  # the sign-test p of the pairs so far


def curtail_look(wins: int, losses: int, pairs: int, n_max: int, alpha: float) -> Curtailed:
    """Whether the fixed verdict at n_max is already settled by W, L after `pairs` pairs."""
    p = sign_p(wins, losses)
    r = n_max - pairs
    if r <= 0:
        v = fixed_verdict(wins, losses, alpha)
        return Curtailed("decided" if v else "n_max", pairs, v, p)
    worst_up = fixed_verdict(wins, losses + r, alpha)  # all remaining go to the baseline
    worst_down = fixed_verdict(wins + r, losses, alpha)  # all remaining go to the compared
    if worst_up == 1:
        return Curtailed("decided", pairs, 1, p)
    if worst_down == -1:
        return Curtailed("decided", pairs, -1, p)
    best_up = fixed_verdict(wins + r, losses, alpha)
    best_down = fixed_verdict(wins, losses + r, alpha)
    if best_up != 1 and best_down != -1:
        return Curtailed("futile", pairs, 0, p)
    return Curtailed("continue", pairs, 0, p)


def run_curtail(signs: list[int], n_max: int, alpha: float, futility: bool = True) -> Curtailed:
    """Replay the curtailed rule over the stored pairs' signs in completion order: the first
    pair at which the verdict is settled (futility stops only when `futility`)."""
    w = l = 0
    last = Curtailed("continue", 0, 0, 1.0)
    for i, s in enumerate(signs[:n_max], start=1):
        w += s > 0
        l += s < 0
        last = curtail_look(w, l, i, n_max, alpha)
        if last.state == "futile" and not futility:
            last = Curtailed("continue", i, 0, last.p_value)
        if last.state != "continue":
            return last
    return last


def curtail_exact(
    pw: float, pl: float, n_max: int, alpha: float = 0.05, futility: bool = True
) -> tuple[float, float]:
    """(reject rate, mean pairs) of the curtailed rule for independent pairs with P(win) = pw,
    P(loss) = pl, exactly, by pushing the probability of each (W, L) state one pair at a
    time. The reject rate is the fixed design's (curtailment changes no verdict)."""
    alive = {(0, 0): 1.0}
    reject = pairs = 0.0
    pt = 1.0 - pw - pl
    for n in range(1, n_max + 1):
        nxt: dict[tuple[int, int], float] = {}
        for (w, l), q in alive.items():
            for key, pr in (((w + 1, l), pw), ((w, l + 1), pl), ((w, l), pt)):
                if pr > 0:
                    nxt[key] = nxt.get(key, 0.0) + q * pr
        alive = {}
        for (w, l), q in nxt.items():
            lk = curtail_look(w, l, n, n_max, alpha)
            state = "continue" if lk.state == "futile" and not futility else lk.state
            if state == "continue":
                alive[(w, l)] = q
                continue
            pairs += n * q
            reject += q if lk.direction else 0.0
    return reject, pairs + n_max * sum(alive.values())
