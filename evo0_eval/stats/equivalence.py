"""Reproduction as a question with an answer: is this campaign's rate within a stated margin
of the published one? A non-significant consistency p is not evidence of reproduction (it is
what too few trials give); an equivalence test is: two one-sided tests (TOST) that the
difference lies above -margin and below +margin.

Each one-sided test is *exact unconditional* (Chan 1998, "Exact tests of equivalence and
efficacy with a non-zero lower bound for comparative studies", Stat Med 17:1403-1413): the
tables are ordered by the Farrington-Manning score statistic at the margin (the asymptotic
score TOST's own statistic: Miettinen-Nurminen's differs by a constant factor, so the order
is the same), and the p-value is the largest tail probability over the nuisance rate on the
null boundary p - p_ref = -+margin. The asymptotic score TOST (statsmodels) was liberal: size
0.057-0.059 at margin 0.15 and 0.11-0.16 at 0.3 for 10-20 trials per arm; the exact one holds
its size at every n (tests/stats/test_equivalence_size.py enumerates it).
"""

from __future__ import annotations

import math
from functools import lru_cache
from typing import Any

from evo0_eval.stats.common import MIN_N, check_counts

DEFAULT_MARGIN = 0.15
TOST_TEST = "TOST equivalence, two one-sided exact unconditional score tests (Chan 1998)"
GRID = 400  # nuisance grid points on the null boundary (refined around the largest)
TIE = 1e-9  # score ties: a table equal to the observed one counts as extreme


def fm_score(x1: Any, n1: int, x2: Any, n2: int, delta: float) -> Any:
    """Farrington-Manning score z of H: p1 - p2 = delta (numpy arrays of counts), with the
    closed-form constrained maximum-likelihood rates (Farrington & Manning 1990, Stat Med
    9:1447; Miettinen & Nurminen 1985 without their n/(n-1) factor)."""
    import numpy as np

    p1, p2 = np.asarray(x1, float) / n1, np.asarray(x2, float) / n2
    t = n2 / n1
    a = 1 + t
    b = -(1 + t + p1 + t * p2 + delta * (t + 2))
    c = delta * delta + delta * (2 * p1 + t + 1) + p1 + t * p2
    d = -p1 * delta * (1 + delta)
    v = b**3 / (27 * a**3) - b * c / (6 * a * a) + d / (2 * a)
    u = np.sign(v) * np.sqrt(np.maximum(b * b / (9 * a * a) - c / (3 * a), 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(u == 0, 0.0, v / np.where(u == 0, 1.0, u**3))
    w = (math.pi + np.arccos(np.clip(ratio, -1.0, 1.0))) / 3
    r1 = np.clip(2 * u * np.cos(w) - b / (3 * a), 0.0, 1.0)
    r2 = np.clip(r1 - delta, 0.0, 1.0)
    var = r1 * (1 - r1) / n1 + r2 * (1 - r2) / n2
    diff = p1 - p2 - delta
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(var > 0, diff / np.sqrt(np.where(var > 0, var, 1.0)), np.sign(diff) * np.inf)
    return np.where(diff == 0, 0.0, z)


@lru_cache(maxsize=64)
def _scores(n1: int, n2: int, delta: float) -> Any:
    """The score of every table (x1, x2), flattened row-major."""
    import numpy as np

    x1, x2 = np.meshgrid(np.arange(n1 + 1), np.arange(n2 + 1), indexing="ij")
    z = fm_score(x1, n1, x2, n2, delta).ravel()
    z.flags.writeable = False
    return z


def _table_probs(n1: int, n2: int, rate2: Any, delta: float) -> Any:
    """P(table) for each nuisance rate p2 in `rate2` with p1 = p2 + delta (rows: rates)."""
    import numpy as np
    from scipy.stats import binom

    rate2 = np.atleast_1d(np.asarray(rate2, float))
    r1 = np.clip(rate2 + delta, 0.0, 1.0)
    f1 = binom.pmf(np.arange(n1 + 1)[None, :], n1, r1[:, None])
    f2 = binom.pmf(np.arange(n2 + 1)[None, :], n2, rate2[:, None])
    return (f1[:, :, None] * f2[:, None, :]).reshape(len(rate2), -1)


def _boundary(delta: float) -> tuple[float, float]:
    """The nuisance range of p2 on the null boundary p1 - p2 = delta."""
    return max(0.0, -delta), min(1.0, 1.0 - delta)


@lru_cache(maxsize=64)
def _grid_probs(n1: int, n2: int, delta: float) -> tuple[Any, Any]:
    import numpy as np

    lo, hi = _boundary(delta)
    grid = np.linspace(lo, hi, GRID)
    probs = _table_probs(n1, n2, grid, delta)
    probs.flags.writeable = False
    return grid, probs


def one_sided_exact(x1: int, n1: int, x2: int, n2: int, delta: float, upper: bool) -> float:
    """Exact unconditional p of H0: p1 - p2 <= delta (upper=False: large scores reject) or
    H0: p1 - p2 >= delta (upper=True: small scores reject): the supremum over the boundary of
    the probability of a table at least as extreme, on a grid refined around its maximum."""
    import numpy as np
    from scipy.optimize import minimize_scalar

    z = _scores(n1, n2, delta)
    z_obs = z[x1 * (n2 + 1) + x2]
    mask = (z <= z_obs + TIE) if upper else (z >= z_obs - TIE)
    grid, probs = _grid_probs(n1, n2, delta)
    tail = probs @ mask
    i = int(np.argmax(tail))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, len(grid) - 1)]
    best = float(tail[i])
    if hi > lo:
        res = minimize_scalar(
            lambda r: -float(_table_probs(n1, n2, r, delta)[0] @ mask),
            bounds=(lo, hi),
            method="bounded",
            options={"xatol": 1e-10},
        )
        best = max(best, -float(res.fun))
    return min(max(best, 0.0), 1.0)


def tost_p(k: int, n: int, k_ref: int, n_ref: int, margin: float = DEFAULT_MARGIN) -> float | None:
    """p of H0: |p - p_ref| >= margin (small p: equivalent within the margin); None below
    MIN_N trials in either arm. The larger of the two exact one-sided p-values, so the
    test's size is at most alpha wherever the difference is at least the margin."""
    check_counts(k, n)
    check_counts(k_ref, n_ref)
    if not 0 < margin < 1:
        raise ValueError(f"margin must be between 0 and 1, not {margin}")
    if min(n, n_ref) < MIN_N:
        return None
    lower = one_sided_exact(k, n, k_ref, n_ref, -margin, upper=False)
    upper = one_sided_exact(k, n, k_ref, n_ref, margin, upper=True)
    return max(lower, upper)
