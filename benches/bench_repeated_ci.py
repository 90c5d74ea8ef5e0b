"""Repeated confidence intervals of the group-sequential rule: coverage over the validity grid.

1. Exact simultaneous coverage (the interval of every look covers p_compared - p_baseline),
   enumerated over the paired multinomial (`stats.repeated_ci.simultaneous_coverage`): a
   lower bound on the coverage at whatever look the rule stops. Grid: both arms' rates in
   {0, 0.05, 0.3, 0.5, 0.95, 1}, within-pair correlation rho in {most negative feasible, 0,
   0.5}, n_max 10/20/50, O'Brien-Fleming and Pocock spending, looks (0.5, 1) and
   (1/3, 2/3, 1), alpha 0.05 and 0.025 (two compared policies, Bonferroni). Each table cell is
   the minimum over rho.
2. Coverage at the stopping look through the rule itself (`run_group_sequential`), REPS
   simulated cells per setting, with its Monte Carlo SE, beside the old interval (Wald, SE
   floored at 1e-6) on the same stopped data.

    PYTHONPATH=$PWD python benches/bench_repeated_ci.py [REPS]
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from evo0_eval.stats import sequential as sq
from evo0_eval.stats.repeated_ci import pair_probabilities, simultaneous_coverage

RATES = (0.0, 0.05, 0.3, 0.5, 0.95, 1.0)
RHOS = (-1.0, 0.0, 0.5)
DESIGNS = [
    (n_max, spending, looks, alpha)
    for alpha in (0.05, 0.025)
    for looks in ((0.5, 1.0), (1 / 3, 2 / 3, 1.0))
    for spending in ("obrien-fleming", "pocock")
    for n_max in (10, 20, 50)
]
AT_STOP = [(0.3, 0.3, 0.0), (0.1, 0.9, 0.0), (0.0, 0.9, 0.0), (0.5, 0.5, -1.0), (0.3, 0.6, 0.5)]


def grid() -> float:
    worst = 1.0
    print("## Exact simultaneous coverage (minimum over rho), rows baseline, columns compared\n")
    for n_max, spending, looks, alpha in DESIGNS:
        at = sq.look_pairs(looks, n_max)
        zs = sq.gs_boundaries(tuple(n / n_max for n in at), alpha, spending)
        print(f"### n_max {n_max}, {spending}, looks at pairs {at}, alpha {alpha}\n")
        print("| baseline \\ compared | " + " | ".join(f"{p:g}" for p in RATES) + " |")
        print("|---" * (len(RATES) + 1) + "|")
        low = 1.0
        for pb in RATES:
            row = [min(simultaneous_coverage(pb, pc, r, at, zs) for r in RHOS) for pc in RATES]
            low = min(low, *row)
            print(f"| {pb:g} | " + " | ".join(f"{c:.4f}" for c in row) + " |")
        print(f"\nminimum {low:.4f} (nominal {1 - alpha:.3f})\n", flush=True)
        worst = min(worst, low - (1 - alpha))
    return worst


def old_wald(xb: int, xc: int, n: int, c: float) -> tuple[float, float]:
    """The interval before issue 22: diff +- c * SE (unpooled), SE floored at 1e-6."""
    pb, pc = xb / n, xc / n
    se = math.sqrt(max(pb * (1 - pb) + pc * (1 - pc), 1e-12) / n)
    half = c * se if math.isfinite(c) else 1.0
    return (max(-1.0, pc - pb - half), min(1.0, pc - pb + half))


def at_stop(reps: int) -> None:
    print("## Coverage at the stopping look, the rule itself (O'Brien-Fleming, looks 0.5, 1)\n")
    print("| baseline | compared | rho | n_max | coverage (new) | MC SE | old Wald |")
    print("|---|---|---|---|---|---|---|")
    rng = np.random.default_rng(22)
    for n_max in (10, 20, 50):
        at = sq.look_pairs((0.5, 1.0), n_max)
        zs = sq.gs_boundaries(tuple(n / n_max for n in at), 0.05, "obrien-fleming")
        for pb, pc, rho in AT_STOP:
            qb, qc, _ = pair_probabilities(pb, pc, rho)
            both = pb - qb
            theta = pc - pb
            new = old = 0
            for _ in range(reps):
                u = rng.random(n_max)
                pairs = [
                    (1, 1)
                    if x < both
                    else (1, 0)
                    if x < both + qb
                    else (0, 1)
                    if x < pb + qc
                    else (0, 0)
                    for x in u
                ]
                look = sq.run_group_sequential(pairs, n_max, 0.05, (0.5, 1.0), "obrien-fleming")
                lo, hi = look.ci or (-1.0, 1.0)
                new += lo - 1e-12 <= theta <= hi + 1e-12
                k = at.index(look.pairs)
                xb = sum(b for b, _ in pairs[: look.pairs])
                xc = sum(c for _, c in pairs[: look.pairs])
                lo, hi = old_wald(xb, xc, look.pairs, zs[k])
                old += lo - 1e-12 <= theta <= hi + 1e-12
            cov = new / reps
            se = math.sqrt(cov * (1 - cov) / reps)
            print(f"| {pb} | {pc} | {rho} | {n_max} | {cov:.4f} | {se:.4f} | {old / reps:.4f} |")
    print()


def main() -> None:
    reps = int(sys.argv[1]) if len(sys.argv) > 1 else 20_000
    worst = grid()
    print(f"smallest coverage minus nominal over the grid: {worst:+.4f}\n")
    at_stop(reps)


if __name__ == "__main__":
    main()
