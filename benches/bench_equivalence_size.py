"""Size of the reproduction check's equivalence test, exact (issue 22, item 10b), and the false
positives of the sweep's largest-drop test on flat sweeps (item 10c).

Equivalence: every (k, k_ref) table is judged once; the size is the largest rejection
probability on a 1001-point grid of the null boundary |p - p_ref| = margin, for the exact TOST
(`stats.equivalence.tost_p`) and, as the baseline of the same run, the asymptotic score TOST
it replaced (statsmodels `tost_proportions_2indep`, method "score").
Sweep: the exact false-positive rate over every outcome of m values of n trials at a common
rate p, of the max-type permutation test (`stats.maxdrop`).

    PYTHONPATH=$PWD python benches/bench_equivalence_size.py
"""

from __future__ import annotations

import itertools
import math
import sys
import warnings
from pathlib import Path

import numpy as np
from scipy.stats import binom

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from evo0_eval.stats.equivalence import tost_p
from evo0_eval.stats.maxdrop import max_drop_p

SETTINGS = [
    (10, 10, 0.3),
    (20, 10, 0.3),
    (20, 20, 0.3),
    (20, 20, 0.15),
    (30, 30, 0.15),
    (50, 50, 0.15),
]
SWEEPS = [(3, 10, 0.5), (4, 10, 0.5), (3, 20, 0.3), (3, 20, 0.9)]


def asymptotic(k: int, n: int, kr: int, nr: int, m: float) -> float:
    from statsmodels.stats.proportion import tost_proportions_2indep

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        p = float(tost_proportions_2indep(k, n, kr, nr, -m, m, method="score").pvalue)
    return min(max(p, 0.0), 1.0) if math.isfinite(p) else 1.0


def size(test, n: int, nr: int, m: float) -> float:
    rej = np.array(
        [[(test(k, n, kr, nr, m) or 1.0) < 0.05 for kr in range(nr + 1)] for k in range(n + 1)]
    )
    best = 0.0
    for d in (-m, m):
        for pr in np.linspace(max(0.0, -d), min(1.0, 1.0 - d), 1001):
            prob = np.outer(binom.pmf(range(n + 1), n, pr + d), binom.pmf(range(nr + 1), nr, pr))
            best = max(best, float((prob * rej).sum()))
    return best


def sweep_fpr(m: int, n: int, p: float) -> float:
    pmf, seen, fpr = binom.pmf(range(n + 1), n, p), {}, 0.0
    for ks in itertools.product(range(n + 1), repeat=m):
        key = tuple(sorted(ks))
        if key not in seen:
            seen[key] = max_drop_p(list(key), [n] * m)
        fpr += math.prod(pmf[k] for k in ks) if seen[key] < 0.05 else 0.0
    return fpr


def main() -> None:
    print("| n | n_ref | margin | size exact TOST | size asymptotic score TOST |")
    print("|---|---|---|---|---|")
    for n, nr, m in SETTINGS:
        print(
            f"| {n} | {nr} | {m} | {size(tost_p, n, nr, m):.4f} | {size(asymptotic, n, nr, m):.4f} |",
            flush=True,
        )
    print("\n| values | trials | rate | false positives, max-drop test |")
    print("|---|---|---|---|")
    for m, n, p in SWEEPS:
        print(f"| {m} | {n} | {p} | {sweep_fpr(m, n, p):.4f} |", flush=True)


if __name__ == "__main__":
    main()
