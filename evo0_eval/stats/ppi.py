"""Sim-assisted estimates: prediction-powered inference with power tuning (PPI++).

Why: a real trial costs a person and a robot for minutes, while the sim twin runs the same
cells and initial conditions almost for free.  Prediction-powered inference (Angelopoulos,
Bates, Fannjiang, Jordan, Zrnic, "Prediction-powered inference", *Science* 382, 2023) uses the
twin's outcome `f` on many unlabelled (sim-only) trials and corrects its bias with the `n`
real trials that have a paired twin prediction.  PPI++ (Angelopoulos, Duchi, Zrnic, "PPI++:
Efficient prediction-powered inference", 2024) adds a tuning weight λ so that

    θ̂_λ = mean(Y − λ·f) + λ·mean(f̃)

has the smallest variance ``Var(Y − λf)/n + λ²·Var(f̃)/N``, i.e.
``λ* = Cov(Y, f) / ((1 + n/N)·Var(f))``, estimated from the data and clipped to [0, 1]: with
λ = 0 it is the classic mean, so a useless twin costs (asymptotically) nothing, and a biased
twin shifts nothing — the rectifier `mean(Y − λf)` removes the bias whatever λ.

Small n: the paper's interval is the normal (CLT) one.  With 10–20 real trials it
undercovers (like the Wald interval for a binomial rate: a sample of all failures has zero
variance; and λ is fitted on the same trials).  `ppi_mean` therefore uses a Student t
quantile with n − 2 degrees of freedom (one for the mean, one for λ) and, for bounded
outcomes, the Agresti–Coull device applied to the rectifier: the variance is computed with
z²/2 pseudo-trials at each bound of the outcome's range, paired with the mean prediction (so
they add outcome variance, not correlation), and the interval is centred on that adjusted
estimate.  The coverage this buys (and its cost in width) is measured in
benches/bench_ppi_coverage.py and docs/ppi.md.

"Effective real trials" is ``n × Var_classic / Var_PPI``: how many real trials the classic mean
would need for the PPI variance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

METHOD = (
    "PPI++ (power-tuned prediction-powered inference), t interval with Agresti–Coull pseudo-trials"
)
MIN_PPI_N = 3


@dataclass(frozen=True)
class PPIEstimate:
    """One sim-assisted estimate beside its classic counterpart."""

    estimate: float
    ci_low: float
    ci_high: float
    lam: float
    se: float
    classic_estimate: float
    classic_se: float
    n: int
    n_unlabelled: int
    effective_trials: float
    ci_centre: float
    ci_se: float
    df: float


@lru_cache(maxsize=256)
def _t_quantile(p: float, df: float) -> float:
    from scipy import stats

    return float(stats.t.ppf(p, df))


@lru_cache(maxsize=16)
def _z_quantile(p: float) -> float:
    from scipy import stats

    return float(stats.norm.ppf(p))


def _arrays(
    y: Sequence[float], f: Sequence[float], f_unlabelled: Sequence[float]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ya = np.asarray(y, dtype=float)
    fa = np.asarray(f, dtype=float)
    fu = np.asarray(f_unlabelled, dtype=float)
    if ya.shape != fa.shape or ya.ndim != 1:
        raise ValueError(
            "real outcomes and their paired predictions must be 1-d and of equal length"
        )
    if ya.size < MIN_PPI_N:
        raise ValueError(f"PPI needs at least {MIN_PPI_N} paired real trials, got {ya.size}")
    if fu.ndim != 1 or fu.size < 1:
        raise ValueError("PPI needs at least one unlabelled prediction")
    if not (np.all(np.isfinite(ya)) and np.all(np.isfinite(fa)) and np.all(np.isfinite(fu))):
        raise ValueError("outcomes and predictions must be finite")
    return ya, fa, fu


def tuned_lambda(y: np.ndarray, f: np.ndarray, f_unlabelled: np.ndarray) -> float:
    """The power-tuning weight λ* = Cov(Y, f) / ((1 + n/N) Var(f)), clipped to [0, 1].

    Var(f) pools labelled and unlabelled predictions (both estimate the same quantity);
    a constant twin (Var 0) gets λ = 0: it carries no information.
    """
    n, big_n = y.size, f_unlabelled.size
    var_f = float(np.var(np.concatenate([f, f_unlabelled]), ddof=1)) if n + big_n > 1 else 0.0
    if var_f <= 0.0:
        return 0.0
    cov = float(np.cov(y, f, ddof=1)[0, 1])
    lam = cov / ((1.0 + n / big_n) * var_f)
    return float(min(1.0, max(0.0, lam)))


def _variance(y: np.ndarray, f: np.ndarray, fu: np.ndarray, lam: float, ddof: int = 1) -> float:
    n, big_n = y.size, fu.size
    rect = y - lam * f
    var_u = float(np.var(fu, ddof=1)) if big_n > 1 else 0.0
    return (
        float(np.sum((rect - rect.mean()) ** 2) / max(n - ddof, 1)) / n + lam * lam * var_u / big_n
    )


def ppi_mean(
    y: Sequence[float],
    f: Sequence[float],
    f_unlabelled: Sequence[float],
    alpha: float = 0.05,
    bounds: tuple[float, float] | None = (0.0, 1.0),
) -> PPIEstimate:
    """PPI++ estimate and interval for the mean of Y (a success rate when Y is 0/1).

    `y[i]` and `f[i]` are the real outcome and the twin's outcome on the same cell and
    initial condition; `f_unlabelled` are the twin's other trials of the cell.  `bounds` is
    the outcome's range (None: unbounded, no pseudo-trials).
    """
    ya, fa, fu = _arrays(y, f, f_unlabelled)
    n = ya.size
    lam = tuned_lambda(ya, fa, fu)
    est = float(np.mean(ya - lam * fa) + lam * np.mean(fu))
    var = _variance(ya, fa, fu, lam)
    classic_var = float(np.var(ya, ddof=1)) / n
    centre, var_ci = est, var
    if bounds is not None:
        centre, var_ci = _pseudo_adjusted(ya, fa, fu, lam, bounds, alpha)
    else:
        var_ci = _variance(ya, fa, fu, lam, ddof=2)
    q = _t_quantile(1 - alpha / 2, max(n - 2, 1))
    half = q * math.sqrt(max(var_ci, 0.0))
    lo, hi = centre - half, centre + half
    if bounds is not None:
        lo, hi = max(lo, bounds[0]), min(hi, bounds[1])
    eff = n * classic_var / var if var > 0 else float(n)
    return PPIEstimate(
        est,
        lo,
        hi,
        lam,
        math.sqrt(var),
        float(np.mean(ya)),
        math.sqrt(classic_var),
        n,
        fu.size,
        float(eff),
        centre,
        math.sqrt(max(var_ci, 0.0)),
        float(max(n - 2, 1)),
    )


def _pseudo_adjusted(
    ya: np.ndarray,
    fa: np.ndarray,
    fu: np.ndarray,
    lam: float,
    bounds: tuple[float, float],
    alpha: float,
) -> tuple[float, float]:
    """Agresti–Coull on the rectifier: z²/2 pseudo-trials at each bound, paired with the
    mean prediction; returns the adjusted centre and variance."""
    z2 = _z_quantile(1 - alpha / 2) ** 2
    k = z2 / 2.0
    fbar = float(np.mean(np.concatenate([fa, fu])))
    w = np.concatenate([np.ones(ya.size), [k, k]])
    yy = np.concatenate([ya, [bounds[0], bounds[1]]])
    ff = np.concatenate([fa, [fbar, fbar]])
    rect = yy - lam * ff
    m = float(np.sum(w * rect) / np.sum(w))
    n_t = float(np.sum(w))
    var_rect = float(np.sum(w * (rect - m) ** 2) / (n_t - 2))
    var_u = float(np.var(fu, ddof=1)) if fu.size > 1 else 0.0
    return m + lam * float(np.mean(fu)), var_rect / n_t + lam * lam * var_u / fu.size


def ppi_difference(a: PPIEstimate, b: PPIEstimate, alpha: float = 0.05) -> PPIEstimate:
    """θ_a − θ_b from two independent arms' PPI++ estimates (each arm tuned on its own,
    which minimises the sum of variances); t quantile with Welch–Satterthwaite df.

    Each arm's adjusted centre and standard error (which carry the small-n correction) are
    combined, so the difference inherits each arm's adjustment.
    """
    va, vb = a.ci_se**2, b.ci_se**2
    df = _welch_df(va, a.n, vb, b.n)
    q = _t_quantile(1 - alpha / 2, df)
    est = a.estimate - b.estimate
    centre = a.ci_centre - b.ci_centre
    half = q * math.sqrt(va + vb)
    var = a.se**2 + b.se**2
    classic_var = a.classic_se**2 + b.classic_se**2
    eff = (a.n + b.n) * classic_var / var if var > 0 else float(a.n + b.n)
    return PPIEstimate(
        est,
        centre - half,
        centre + half,
        float("nan"),
        math.sqrt(var),
        a.classic_estimate - b.classic_estimate,
        math.sqrt(classic_var),
        a.n + b.n,
        a.n_unlabelled + b.n_unlabelled,
        float(eff),
        centre,
        math.sqrt(va + vb),
        df,
    )


def _welch_df(va: float, na: int, vb: float, nb: int) -> float:
    num = (va + vb) ** 2
    den = (va**2 / (na - 1) if va > 0 else 0.0) + (vb**2 / (nb - 1) if vb > 0 else 0.0)
    return num / den if den > 0 else float(na + nb - 2)
