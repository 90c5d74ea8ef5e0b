"""PPI++ (evo0_eval.stats.ppi) against an independent numpy computation, and its coverage
by a fixed-seed simulation (the full grid is benches/bench_ppi_coverage.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from evo0_eval.stats.ppi import ppi_difference, ppi_mean, tuned_lambda


def _reference(y, f, fu, alpha=0.05):
    """PPI++ written out from the paper's formulas, loop by loop."""
    n, big_n = len(y), len(fu)
    my, mf = sum(y) / n, sum(f) / n
    allf = list(f) + list(fu)
    mall = sum(allf) / len(allf)
    var_f = sum((v - mall) ** 2 for v in allf) / (len(allf) - 1)
    cov = sum((a - my) * (b - mf) for a, b in zip(y, f)) / (n - 1)
    lam = min(1.0, max(0.0, cov / ((1 + n / big_n) * var_f)))
    mu = sum(fu) / big_n
    est = sum(a - lam * b for a, b in zip(y, f)) / n + lam * mu
    rect = [a - lam * b for a, b in zip(y, f)]
    mr = sum(rect) / n
    var_u = sum((v - mu) ** 2 for v in fu) / (big_n - 1)
    var = sum((r - mr) ** 2 for r in rect) / (n - 1) / n + lam**2 * var_u / big_n
    classic = sum((a - my) ** 2 for a in y) / (n - 1) / n
    # the interval: z²/2 pseudo-trials at 0 and 1 paired with the mean prediction, t(n − 2)
    k = stats.norm.ppf(1 - alpha / 2) ** 2 / 2
    ys, fs, ws = list(y) + [0.0, 1.0], list(f) + [mall, mall], [1.0] * n + [k, k]
    rs = [a - lam * b for a, b in zip(ys, fs)]
    wt = sum(ws)
    m = sum(w * r for w, r in zip(ws, rs)) / wt
    vr = sum(w * (r - m) ** 2 for w, r in zip(ws, rs)) / (wt - 2)
    half = stats.t.ppf(1 - alpha / 2, n - 2) * math.sqrt(vr / wt + lam**2 * var_u / big_n)
    centre = m + lam * mu
    return lam, est, var, classic, max(0.0, centre - half), min(1.0, centre + half)


def test_matches_independent_computation():
    rng = np.random.default_rng(7)
    y = rng.integers(0, 2, 14).astype(float)
    f = np.where(rng.random(14) < 0.8, y, 1 - y)
    fu = rng.integers(0, 2, 60).astype(float)
    lam, est, var, classic, lo, hi = _reference(list(y), list(f), list(fu))
    e = ppi_mean(y, f, fu)
    assert e.lam == pytest.approx(lam) and 0 < e.lam <= 1
    assert e.estimate == pytest.approx(est)
    assert e.se**2 == pytest.approx(var)
    assert e.classic_se**2 == pytest.approx(classic)
    assert (e.ci_low, e.ci_high) == (pytest.approx(lo), pytest.approx(hi))
    assert e.effective_trials == pytest.approx(14 * classic / var)
    assert e.effective_trials > 14  # a good twin is worth more than its real trials


def test_lambda_clipped_and_constant_twin():
    y = np.array([1.0, 0, 1, 0, 1, 0])
    # anti-correlated twin: λ* < 0 → clipped to 0, the classic mean
    assert tuned_lambda(y, 1 - y, np.array([0.0, 1.0] * 20)) == 0.0
    e = ppi_mean(y, np.zeros(6), np.zeros(30))
    assert e.lam == 0.0 and e.estimate == pytest.approx(0.5)
    assert e.effective_trials == pytest.approx(6)


def test_biased_twin_is_rectified():
    """A twin that succeeds everywhere the real robot does, plus 30 % more, moves the
    estimate by nothing on average: the rectifier removes the bias."""
    rng = np.random.default_rng(11)
    ests = []
    for _ in range(400):
        y = (rng.random(20) < 0.3).astype(float)
        f = np.maximum(y, rng.random(20) < 0.3)
        zu = rng.random(200) < 0.3
        fu = np.maximum(zu, rng.random(200) < 0.3).astype(float)
        ests.append(ppi_mean(y, f, fu).estimate)
    assert abs(np.mean(ests) - 0.3) < 0.01


def test_difference_combines_arms():
    rng = np.random.default_rng(2)
    ya, yb = (rng.random(12) < 0.7).astype(float), (rng.random(12) < 0.2).astype(float)
    a = ppi_mean(ya, ya, (rng.random(50) < 0.7).astype(float))
    b = ppi_mean(yb, yb, (rng.random(50) < 0.2).astype(float))
    d = ppi_difference(a, b)
    assert d.estimate == pytest.approx(a.estimate - b.estimate)
    assert d.se == pytest.approx(math.hypot(a.se, b.se))
    assert d.ci_low < d.estimate < d.ci_high


def test_bad_input():
    with pytest.raises(ValueError, match="equal length"):
        ppi_mean([1, 0, 1], [1, 0], [0, 1])
    with pytest.raises(ValueError, match="at least 3"):
        ppi_mean([1, 0], [1, 0], [0, 1])
    with pytest.raises(ValueError, match="unlabelled"):
        ppi_mean([1, 0, 1], [1, 0, 1], [])


def _draw(rng, n, big_n, p, q, r):
    z = rng.standard_normal((n, 2))
    z[:, 1] = r * z[:, 0] + math.sqrt(1 - r * r) * z[:, 1]
    y = (z[:, 0] < stats.norm.ppf(p)).astype(float)
    f = (z[:, 1] < stats.norm.ppf(q)).astype(float)
    fu = (rng.standard_normal(big_n) < stats.norm.ppf(q)).astype(float)
    return y, f, fu


@pytest.mark.parametrize(
    ("n", "p", "q", "r"), [(10, 0.2, 0.4, 0.9), (15, 0.5, 0.5, 0.0), (20, 0.67, 0.67, 0.6)]
)
def test_coverage_small_n_fixed_seed(n, p, q, r):
    """Coverage of the 95 % interval at the small n the project meets, one of them with a
    biased twin: within 3 Monte-Carlo standard errors of 0.95 or above."""
    rng = np.random.default_rng(1000 + n)
    reps = 1500
    cover = 0
    for _ in range(reps):
        e = ppi_mean(*_draw(rng, n, 100, p, q, r))
        cover += e.ci_low <= p <= e.ci_high
    mc = math.sqrt(0.95 * 0.05 / reps)
    assert cover / reps >= 0.95 - 3 * mc
