"""Size of the betting rule (`stopping: {rule: betting}`, issue 23 section 2) over the settings
a lab meets, by Monte Carlo through the rule code a campaign replays, and exactly where the
difference takes few values.

Monte Carlo grid (REPS simulated cells per setting, default 20,000): binary cells with every
pair discordant (p = 0.5, rho = -1), independent (p = 0.5), many ties (p = 0.9) and the most
negative correlation p = 0.2 allows; ring-scored cells (rings 0..5) with uniform and realistic
ring laws under independence, a strong comonotone mixture (rho 0.9) and the antitone coupling
(rho -1: the most discordant pairs those rings allow), a law with 90 % of scores at 5 (many
ties); a staged cell of three stages (stages passed 0..3) under the antitone coupling; and two
NON-exchangeable pairs of equal mean (the rule's null is a zero mean difference, wider than
exchangeability): a baseline always at ring 3 against a compared policy at 0 or 5 (mean 3),
and the reverse. n_max 10, 20, 40 and 60, alpha 0.05, futility on (the rule's default).
`upper` is the one-sided 99 % Clopper-Pearson bound of the simulated size.

Exact: `stats.betting.exact_operating` (the count-vector programme, no futility) on the laws
of mean zero that test a bounded-mean test hardest: every pair +-1, skewed two-point laws
{-1, +a} and {-a, +1}, and 90 % ties.

    PYTHONPATH=$PWD python benches/bench_ordinal_validity.py [REPS]   (default 20000)
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
from scipy.stats import beta

from evo0_eval.stats import betting as bt
from evo0_eval.stats.sequential_exact import binary_joint, rho_range, ring_joint
from evo0_eval.stats.sequential_sim import simulate

ALPHA = 0.05
N_MAX = (10, 20, 40, 60)
UNIFORM = [1 / 6] * 6
REALISTIC = [0.30, 0.05, 0.10, 0.15, 0.20, 0.20]
TIES = [0.02, 0.02, 0.02, 0.02, 0.02, 0.90]
STAGED = [0.2, 0.3, 0.3, 0.2]  # stages passed 0..3


def _unequal(fixed: int, spread: dict[int, float], top: int = 5) -> np.ndarray:
    """Baseline always `fixed`, compared from `spread`: a pair law of mean difference 0 that
    is not exchangeable."""
    j = np.zeros((top + 1, top + 1))
    for k, p in spread.items():
        j[fixed, k] = p
    return j


SETTINGS = [
    ("binary p 0.5, rho -1 (all discordant)", binary_joint(0.5, 0.5, -1.0)),
    ("binary p 0.5, independent", binary_joint(0.5, 0.5, 0.0)),
    ("binary p 0.9, independent (82 % ties)", binary_joint(0.9, 0.9, 0.0)),
    ("binary p 0.2, most negative rho", binary_joint(0.2, 0.2, rho_range(0.2, 0.2)[0])),
    ("rings uniform, independent", ring_joint(UNIFORM)),
    ("rings uniform, rho -1", ring_joint(UNIFORM, rho=-1.0)),
    ("rings uniform, rho 0.9", ring_joint(UNIFORM, rho=0.9)),
    ("rings realistic, independent", ring_joint(REALISTIC)),
    ("rings realistic, rho -1", ring_joint(REALISTIC, rho=-1.0)),
    ("rings 90 % at 5 (many ties)", ring_joint(TIES)),
    ("stages (3) passed, rho -1", ring_joint(STAGED, rho=-1.0)),
    ("rings 3 vs {0: 0.4, 5: 0.6} (not exchangeable)", _unequal(3, {0: 0.4, 5: 0.6})),
    ("rings {0: 0.4, 5: 0.6} vs 3 (not exchangeable)", _unequal(3, {0: 0.4, 5: 0.6}).T),
]
EXACT = [
    ("+-1 fair (all discordant)", (-1.0, 1.0), (0.5, 0.5)),
    ("{-1, +1/4} (skewed)", (-1.0, 0.25), (0.2, 0.8)),
    ("{-1/4, +1} (skewed)", (-0.25, 1.0), (0.8, 0.2)),
    ("{-1, +1/9} (very skewed)", (-1.0, 1 / 9), (0.1, 0.9)),
    ("-1, 0, +1 with 90 % ties", (-1.0, 0.0, 1.0), (0.05, 0.9, 0.05)),
    ("-1, 0, +1 with 50 % ties", (-1.0, 0.0, 1.0), (0.25, 0.5, 0.25)),
]


def _upper(k: int, n: int) -> float:
    return 1.0 if k >= n else float(beta.ppf(0.99, k + 1, n - k))


def main(reps: int) -> None:
    print(f"betting rule size, alpha {ALPHA}, {reps} simulated cells per setting")
    print(f"load average {os.getloadavg()[0]:.1f}\n")
    head = "| setting | " + " | ".join(f"n_max {n}" for n in N_MAX) + " |"
    print(head)
    print("|---|" + "---|" * len(N_MAX))
    worst = 0.0
    t0 = time.perf_counter()
    for label, law in SETTINGS:
        cells = []
        for n in N_MAX:
            sim = simulate(0.0, 0.0, n, rule=bt.BETTING, alpha=ALPHA, reps=reps, seed=11, joint=law)
            k = round(sim.reject_rate * reps)
            worst = max(worst, sim.reject_rate)
            cells.append(f"{sim.reject_rate:.4f} (upper {_upper(k, reps):.4f})")
        print(f"| {label} | " + " | ".join(cells) + " |")
    print(f"\nlargest simulated size {worst:.4f} (alpha {ALPHA})")
    print("\nexact size (count-vector programme, no futility)\n")
    print("| law of X (mean 0) | " + " | ".join(f"n_max {n}" for n in N_MAX) + " |")
    print("|---|" + "---|" * len(N_MAX))
    for label, values, probs in EXACT:
        sizes = [bt.exact_operating(values, probs, n, ALPHA, futility=False)[0] for n in N_MAX]
        print(f"| {label} | " + " | ".join(f"{s:.5f}" for s in sizes) + " |")
    print(f"\n({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 20_000)
