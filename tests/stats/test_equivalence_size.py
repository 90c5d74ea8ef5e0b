"""The reproduction check's equivalence test holds its size (issue 22, item 10b).

The size is enumerated, not simulated: every (k, k_ref) table is judged once, and the
rejection probability is summed exactly on a fine grid of the null boundary |p - p_ref| =
margin (and inside the null). The asymptotic score TOST had size 0.149 at 10 vs 10 trials and
margin 0.3 (0.113 at 20 vs 20).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import minimize_scalar
from scipy.stats import binom

from evo0_eval.stats.equivalence import tost_p

ALPHA = 0.05


def _rejects(n: int, n_ref: int, margin: float) -> np.ndarray:
    return np.array(
        [
            [(tost_p(k, n, kr, n_ref, margin) or 1.0) < ALPHA for kr in range(n_ref + 1)]
            for k in range(n + 1)
        ]
    )


def _size(rej: np.ndarray, n: int, n_ref: int, margin: float, inside: float = 0.0) -> float:
    """max P(reject) over p - p_ref = +-(margin + inside), a grid not the test's own."""
    best = 0.0
    for d in (-(margin + inside), margin + inside):
        for p_ref in np.linspace(max(0.0, -d), min(1.0, 1.0 - d), 1001)[1:-1]:
            pr = np.outer(
                binom.pmf(range(n + 1), n, p_ref + d), binom.pmf(range(n_ref + 1), n_ref, p_ref)
            )
            best = max(best, float((pr * rej).sum()))
    return best


@pytest.mark.parametrize(("n", "n_ref", "margin"), [(10, 10, 0.3), (20, 10, 0.3), (12, 12, 0.15)])
def test_exact_size_at_most_alpha(n: int, n_ref: int, margin: float) -> None:
    rej = _rejects(n, n_ref, margin)
    assert rej.any() or margin < 0.2  # the test can reject: its size is not trivially zero
    assert _size(rej, n, n_ref, margin) <= ALPHA + 1e-9
    assert _size(rej, n, n_ref, margin, inside=0.05) <= ALPHA + 1e-9


def test_equivalent_when_the_data_say_so() -> None:
    """Not conservative to uselessness: 30/50 vs 30/50 is equivalent within 0.3."""
    p = tost_p(30, 50, 30, 50, 0.3)
    assert p is not None and p < 0.01
    assert (tost_p(30, 50, 30, 50, 0.1) or 1) > ALPHA


def test_score_is_the_constrained_mle_score() -> None:
    """The ordering statistic against a brute-force constrained maximum likelihood."""
    from evo0_eval.stats.equivalence import fm_score

    def brute(x1: int, n1: int, x2: int, n2: int, d: float) -> float:
        lo, hi = max(0.0, -d), min(1.0, 1.0 - d)

        def nll(p2: float) -> float:
            p1, e = p2 + d, 1e-300
            return -(
                x1 * math.log(max(p1, e))
                + (n1 - x1) * math.log(max(1 - p1, e))
                + x2 * math.log(max(p2, e))
                + (n2 - x2) * math.log(max(1 - p2, e))
            )

        grid = np.linspace(lo, hi, 4001)
        g = grid[int(np.argmin([nll(p) for p in grid]))]
        r = minimize_scalar(nll, bounds=(max(lo, g - 1e-3), min(hi, g + 1e-3)), method="bounded")
        p2 = float(r.x)
        p1 = p2 + d
        var = p1 * (1 - p1) / n1 + p2 * (1 - p2) / n2
        return (x1 / n1 - x2 / n2 - d) / math.sqrt(var)

    for x1, x2, d in [(0, 0, -0.3), (3, 7, 0.15), (9, 2, -0.15), (12, 0, 0.2), (5, 5, 0.3)]:
        assert float(fm_score(x1, 12, x2, 9, d)) == pytest.approx(brute(x1, 12, x2, 9, d), abs=1e-4)
