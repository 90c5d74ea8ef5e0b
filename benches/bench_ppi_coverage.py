"""Coverage and width of the 95 % PPI++ interval (evo0_eval.stats.ppi) by simulation.

Real/sim pairs: a Gaussian copula with latent correlation r (0 … 0.9) thresholded at the real
rate p and the twin's rate q (q ≠ p: a biased twin); the twin's unlabelled trials are drawn
from its own margin.  Prints, per setting: coverage of the PPI++ interval, of the classic
Wilson interval (the report's), mean widths and mean effective real trials.

    python benches/bench_ppi_coverage.py [--reps 20000] [--seed 1]
"""

from __future__ import annotations

import argparse
import sys
from functools import lru_cache
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from evo0_eval.stats.ppi import ppi_difference, ppi_mean


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson's score interval in closed form (the report's classic interval; Wilson 1927),
    here so the bench does not pay scipy's per-call cost."""
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return c - h, c + h


@lru_cache(maxsize=64)
def _ppf(p: float) -> float:
    from scipy import stats

    return float(stats.norm.ppf(p))


def draw_pairs(rng, n, big_n, p, q, r, binary=True):
    """n real/twin pairs and big_n unlabelled twin outcomes."""
    from scipy import special

    z = rng.standard_normal((n, 2))
    z[:, 1] = r * z[:, 0] + np.sqrt(1 - r * r) * z[:, 1]
    zu = rng.standard_normal(big_n)
    if binary:
        y = (z[:, 0] < _ppf(p)).astype(float)
        f = (z[:, 1] < _ppf(q)).astype(float)
        fu = (zu < _ppf(q)).astype(float)
        return y, f, fu
    # a bounded score in [0, 1] (ring score / 5): the normal cdf of a shifted latent
    y = special.ndtr(z[:, 0] + _ppf(p))
    f = special.ndtr(z[:, 1] + _ppf(q))
    fu = special.ndtr(zu + _ppf(q))
    return y, f, fu


def true_mean(p, binary):
    from scipy import stats

    if binary:
        return p
    # E Φ(Z + a) = Φ(a / √2)
    return float(stats.norm.cdf(stats.norm.ppf(p) / np.sqrt(2)))


def run_setting(rng, reps, n, big_n, p, q, r, binary=True):
    theta = true_mean(p, binary)
    cov = cov_c = 0
    w_ppi = w_c = eff = 0.0
    for _ in range(reps):
        y, f, fu = draw_pairs(rng, n, big_n, p, q, r, binary)
        e = ppi_mean(y, f, fu)
        cov += e.ci_low <= theta <= e.ci_high
        w_ppi += e.ci_high - e.ci_low
        eff += e.effective_trials
        if binary:
            lo, hi = wilson(int(y.sum()), n)
            cov_c += lo <= theta <= hi
            w_c += hi - lo
    return cov / reps, cov_c / reps, w_ppi / reps, w_c / reps, eff / reps


def run_difference(rng, reps, n, big_n, pa, pb, bias, r):
    cov = 0
    for _ in range(reps):
        a = ppi_mean(*draw_pairs(rng, n, big_n, pa, min(0.99, pa + bias), r))
        b = ppi_mean(*draw_pairs(rng, n, big_n, pb, min(0.99, pb + bias), r))
        d = ppi_difference(a, b)
        cov += d.ci_low <= pa - pb <= d.ci_high
    return cov / reps


def main(argv=None) -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--quick", action="store_true", help="a reduced grid")
    ap.add_argument("--binary-only", action="store_true", help="success rates only")
    args = ap.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    ns = [10, 20] if args.quick else [10, 15, 20, 50]
    rs = [0.0, 0.5, 0.9] if args.quick else [0.0, 0.3, 0.6, 0.9]
    ps = [0.2, 0.5] if args.quick else [0.2, 0.5, 0.67]
    kinds = (True,) if args.binary_only else (True, False)
    print(
        "| outcome | n | N | p | twin q | r | PPI++ cover | Wilson cover | PPI width | Wilson width | eff. trials |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for binary in kinds:
        for n in ns:
            for p in ps:
                for bias in (0.0, 0.2):
                    for r in rs:
                        q = min(0.99, p + bias)
                        c, cc, w, wc, e = run_setting(rng, args.reps, n, 100, p, q, r, binary)
                        kind = "binary" if binary else "score"
                        cw = f"{cc:.4f}" if binary else "–"
                        ww = f"{wc:.3f}" if binary else "–"
                        print(
                            f"| {kind} | {n} | 100 | {p} | {q:.2f} | {r} | {c:.4f} | {cw} | {w:.3f} | {ww} | {e:.1f} |",
                            flush=True,
                        )
    print()
    print("| difference | n per arm | pa | pb | bias | r | PPI++ cover |")
    print("|---|---|---|---|---|---|---|")
    for n in [10, 20]:
        for r in [0.0, 0.9]:
            for bias in (0.0, 0.2):
                c = run_difference(rng, args.reps, n, 100, 0.67, 0.2, bias, r)
                print(f"| difference | {n} | 0.67 | 0.2 | {bias} | {r} | {c:.4f} |", flush=True)


if __name__ == "__main__":
    main()
