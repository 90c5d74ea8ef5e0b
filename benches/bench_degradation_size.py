"""Robustness as degradation: the exact type-I error of the two interaction tests
(`evo0_eval.stats.degradation`) over a grid of no-interaction nulls, and, for contrast, their
rejection rate when the drops are equal in POINTS but not in log-odds (the tests' null is
the log-odds one; docs/degradation-validity.md says why that matters).

Exact, no simulation: every outcome of the four binomials (independent arms, n per cell) or
every discordant-pair outcome of a base and a disturbed cell (paired, m initial conditions
each, outcomes independent given each initial condition's difficulty), weighted by its
probability, p-values cached by the sufficient statistics.

    PYTHONPATH=$PWD python benches/bench_degradation_size.py
"""

from __future__ import annotations

import itertools
import sys
from pathlib import Path

import numpy as np
from scipy.special import expit, logit
from scipy.stats import binom

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from evo0_eval.stats.degradation import interaction_independent, interaction_paired

ALPHA = 0.05


def size_independent(n: int, rates: tuple[float, float, float, float]) -> float:
    """rates: (compared base, compared disturbed, reference base, reference disturbed)."""
    pmf = [binom.pmf(np.arange(n + 1), n, r) for r in rates]
    cache: dict[tuple, float] = {}
    total = 0.0
    for xa, xd, ya, yd in itertools.product(range(n + 1), repeat=4):
        key = (xa + ya, xd + yd, xa + xd, xa)
        if key not in cache:
            cache[key] = interaction_independent((xa, n, ya, n), [(xd, n, yd, n)]).p_value
        if cache[key] <= ALPHA:
            total += pmf[0][xa] * pmf[1][xd] * pmf[2][ya] * pmf[3][yd]
    return total


def pair_law(p_a: np.ndarray, p_b: np.ndarray) -> np.ndarray:
    m = len(p_a)
    law = np.zeros((m + 1, m + 1))
    law[0, 0] = 1.0
    for pa, pb in zip(p_a, p_b):
        win, lose = pa * (1 - pb), (1 - pa) * pb
        new = law * (1 - win - lose)
        new[1:, :] += law[:-1, :] * win
        new[:, 1:] += law[:, :-1] * lose
        law = new
    return law


def size_paired(m: int, base: float, shift: float, beta: float, spread: float) -> float:
    rng = np.random.default_rng(11)
    laws = []
    for s in (0.0, shift):
        a = base + s + spread * rng.standard_normal(m)
        laws.append(pair_law(expit(a + beta), expit(a)))
    total = 0.0
    for a0, b0, a1, b1 in itertools.product(range(m + 1), repeat=4):
        prob = laws[0][a0, b0] * laws[1][a1, b1]
        if prob > 1e-15 and interaction_paired((a0, b0), [(a1, b1)]).p_value <= ALPHA:
            total += prob
    return total


def main() -> None:
    print(f"independent arms, exact size at alpha {ALPHA} (no interaction on log-odds)")
    print("   n  base  shift  beta   size")
    worst = 0.0
    for n in (5, 10, 15):
        for mu, shift, beta in itertools.product((-1.5, 0.0, 2.0), (0.0, -2.0), (0.0, 1.5)):
            a, b = float(expit(mu + beta)), float(expit(mu + shift + beta))
            s = size_independent(n, (a, b, float(expit(mu)), float(expit(mu + shift))))
            worst = max(worst, s)
            print(f"{n:4d} {mu:5.1f} {shift:6.1f} {beta:5.1f} {s:7.4f}")
    print(f"worst independent-arm size: {worst:.4f}")
    print("\npaired (10 initial conditions per cell), exact size at alpha 0.05")
    print(" base  shift  beta  spread   size")
    worst = 0.0
    for base, shift, beta, spread in itertools.product(
        (-1.0, 1.0), (0.0, -2.0), (0.0, 1.5), (0.0, 2.0)
    ):
        s = size_paired(10, base, shift, beta, spread)
        worst = max(worst, s)
        print(f"{base:5.1f} {shift:6.1f} {beta:5.1f} {spread:7.1f} {s:7.4f}")
    print(f"worst paired size: {worst:.4f}")
    print("\nequal drops in POINTS, unequal in log-odds (not the tests' null): rejection rate")
    for n, rates in ((10, (0.95, 0.55, 0.6, 0.2)), (15, (0.95, 0.55, 0.6, 0.2))):
        gap = (logit(rates[0]) - logit(rates[1])) - (logit(rates[2]) - logit(rates[3]))
        print(f"  n {n}, rates {rates} (log-odds gap {gap:+.2f}): {size_independent(n, rates):.4f}")


if __name__ == "__main__":
    main()
