"""`plan --design`: the cheapest valid design for a paired binary cell, found by an exact
search over the designs the stopping rules support — fixed, curtailed fixed, anytime
(n_max), group-sequential (2-5 equally spaced looks, O'Brien-Fleming or Pocock spending,
futility on or off) — with n_max from the fixed design's n up to about 1.5 times it.

Every figure is exact over the paired discordant-pair model (independent pairs; a pair is a
win with P(compared succeeds, baseline fails) = pw, a loss with pl; outcomes within a pair
independent at rates p1, p2 unless a correlation is given), from the rules' own exact
functions (`sequential_exact`, `curtail`): no simulation in the answer. The fixed design is
the exact sign test (McNemar exact) at the smallest n reaching the target power; every rule
is valid for any within-pair dependence, so the size printed (the reject rate at p1 = p2 =
baseline) is at most alpha.

The bound: any sequential test that rejects toward H1 with probability at most alpha/2
under every null law and at least 1 - beta under H1 needs, in expectation under H1, at
least [(1-b) ln((1-b)/a) + b ln(b/(1-a))] / KL pairs (a = alpha/2, b = beta; Wald 1945,
the data-processing inequality for the likelihood ratio at a stopping time), KL the
Kullback-Leibler divergence of the H1 pair law from the nearest null law (same discordance
d, fair signs): d (theta ln 2theta + (1-theta) ln 2(1-theta)), theta = pw / d. No design
can beat it; `wald_bound` is what the bench quotes when the 30 % goal is out of reach.

Pure: imports only the statistics package.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from evo0_eval.stats import curtail as ct
from evo0_eval.stats import sequential as sq
from evo0_eval.stats import sequential_exact as se

OBJECTIVES = ("h1", "average", "minimax")
SPENDINGS = ("obrien-fleming", "pocock")
N_CAP = 400  # the largest fixed n searched


@dataclass(frozen=True)
class Design:
    rule: str  # fixed | curtail | anytime | group-sequential
    n_max: int
    size: float
    power: float
    ess_h0: float
    ess_h1: float
    looks: tuple[float, ...] | None = None
    spending: str | None = None
    futility: bool | None = None
    alpha: float = 0.05
    stopping: dict[str, Any] = field(default_factory=dict)  # the block `--write` writes

    def score(self, objective: str) -> float:
        if objective == "h1":
            return self.ess_h1
        if objective == "average":
            return (self.ess_h0 + self.ess_h1) / 2
        return max(self.ess_h0, self.ess_h1)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["looks"] = list(self.looks) if self.looks else None
        return d


def win_loss(p1: float, p2: float, rho: float = 0.0) -> tuple[float, float]:
    return se.win_loss(se.binary_joint(p1, p2, rho))


def sign_power(pw: float, pl: float, n: int, alpha: float) -> float:
    """Reject rate of the fixed two-sided exact sign test at n pairs (exact sum over D, W)."""
    import numpy as np
    from scipy.stats import binom

    d = pw + pl
    theta = pw / d if d > 0 else 0.5
    total = 0.0
    for dd, q in enumerate(binom.pmf(np.arange(n + 1), n, d)):
        if q < 1e-15 or dd == 0:
            continue
        w = np.arange(dd + 1)
        k = np.maximum(w, dd - w)
        p = np.minimum(1.0, 2.0 * binom.sf(k - 1, dd, 0.5))
        rej = (p <= alpha) & (2 * w != dd)  # the same verdict as `curtail.fixed_verdict`
        total += float(q) * float(binom.pmf(w[rej], dd, theta).sum())
    return float(total)


def fixed_n(pw: float, pl: float, target: float, alpha: float) -> int | None:
    """The smallest n whose fixed sign test reaches `target` power (None up to N_CAP)."""
    for n in range(2, N_CAP + 1):
        if sign_power(pw, pl, n, alpha) >= target:
            return n
    return None


Figures = tuple[float, float]  # (reject rate, mean pairs)


def _gs(
    pw: float, pl: float, n: int, alpha: float, k: int, sp: str, fut: bool
) -> tuple[tuple[float, ...], Figures] | None:
    looks = tuple(round((i + 1) / k, 6) for i in range(k))
    if len(sq.look_pairs(looks, n)) < k:
        return None
    out = se.gs_exact(pw, pl, n, alpha=alpha, looks=looks, spending=sp, futility=fut)
    return None if out is None else (looks, out)


def _smallest(n0: int, hi: int, power_at: Callable[[int], Any]) -> tuple[int, Any] | None:
    """The smallest n in [n0, hi] whose design reaches the target (power_at returns the
    exact figures or None below target): a scan in steps of about n0/16, then one by one
    back over the last step (a design's power rises with n_max but not strictly, so this
    is the smallest n the scan finds, not a bisection's guess)."""
    step = max(1, n0 // 16)
    for n in range(n0, hi + 1, step):
        got = power_at(n)
        if got is not None:
            for m in range(max(n0, n - step + 1), n):
                earlier = power_at(m)
                if earlier is not None:
                    return m, earlier
            return n, got
    return None


def search(
    p1: float,
    p2: float,
    *,
    target: float = 0.8,
    alpha: float = 0.05,
    rho: float = 0.0,
    objective: str = "h1",
    spread: float = 1.5,
) -> dict[str, Any]:
    """The fixed design at the target power and every family's cheapest design reaching it
    (its smallest n_max from the fixed n up to `spread` x that), ranked by `objective`."""
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {', '.join(OBJECTIVES)}")
    pw, pl = win_loss(p1, p2, rho)
    qw, ql = win_loss(p1, p1, rho)  # H0: both at the baseline rate
    n0 = fixed_n(pw, pl, target, alpha)
    if n0 is None:
        return {"fixed": None, "recommended": None, "designs": [], "bound": None}
    hi = max(n0 + 2, math.ceil(spread * n0))
    designs = _fixed_and_curtail(pw, pl, qw, ql, n0, alpha)
    fixed = designs[0]
    designs += _anytime_designs(p1, p2, rho, n0, hi, alpha, target)
    for k in range(2, 6):
        for sp in SPENDINGS:
            for fut in (True, False):
                designs.extend(_gs_design(pw, pl, qw, ql, n0, hi, alpha, target, k, sp, fut))
    best = min(designs, key=lambda d: (round(d.score(objective), 9), d.n_max))
    return {
        "fixed": fixed,
        "recommended": best,
        "designs": designs,
        "bound": wald_bound(pw, pl, alpha, target),
    }


def _fixed_and_curtail(
    pw: float, pl: float, qw: float, ql: float, n0: int, alpha: float
) -> list[Design]:
    """The fixed sign test at n0 and the same test curtailed (same size and power)."""
    fixed = Design(
        "fixed",
        n0,
        sign_power(qw, ql, n0, alpha),
        sign_power(pw, pl, n0, alpha),
        float(n0),
        float(n0),
        alpha=alpha,
        stopping={"rule": "none"},
    )
    r1, e1 = ct.curtail_exact(pw, pl, n0, alpha)
    r0, e0 = ct.curtail_exact(qw, ql, n0, alpha)
    curtailed = Design(
        "curtail",
        n0,
        r0,
        r1,
        e0,
        e1,
        futility=True,
        alpha=alpha,
        stopping={"rule": "curtail", "n_max": n0, "alpha": alpha},
    )
    return [fixed, curtailed]


def _anytime_designs(
    p1: float, p2: float, rho: float, n0: int, hi: int, alpha: float, target: float
) -> list[Design]:
    """The anytime rule, futility on and off, each at its smallest n_max reaching target."""
    designs: list[Design] = []
    for fut in (True, False):

        def anytime_at(n: int, f: bool = fut) -> Figures | None:
            return _ok(se.anytime_exact(p1, p2, n, alpha, f, rho=rho), target)

        got = _smallest(n0, min(hi, sq.ANYTIME_EXACT_MAX), anytime_at)
        if got:
            n, (rw, ew) = got
            s0, h0 = se.anytime_exact(p1, p1, n, alpha, fut, rho=rho)
            designs.append(
                Design(
                    "anytime",
                    n,
                    s0,
                    rw,
                    h0,
                    ew,
                    futility=fut,
                    alpha=alpha,
                    stopping={"rule": "anytime", "n_max": n, "alpha": alpha, "futility": fut},
                )
            )
    return designs


def _ok(figures: Figures | None, target: float) -> Figures | None:
    return figures if figures is not None and figures[0] >= target else None


def _gs_design(
    pw: float,
    pl: float,
    qw: float,
    ql: float,
    n0: int,
    hi: int,
    alpha: float,
    target: float,
    k: int,
    sp: str,
    fut: bool,
) -> list[Design]:
    def at(n: int) -> tuple[tuple[float, ...], Figures] | None:
        g = _gs(pw, pl, n, alpha, k, sp, fut)
        return g if g is not None and g[1][0] >= target else None

    got = _smallest(n0, hi, at)
    if got is None:
        return []
    n, (looks, (r1, e1)) = got
    h0 = se.gs_exact(qw, ql, n, alpha=alpha, looks=looks, spending=sp, futility=fut)
    if h0 is None:
        return []
    block = {
        "rule": "group-sequential",
        "n_max": n,
        "alpha": alpha,
        "looks": list(looks),
        "spending": sp,
        "futility": fut,
    }
    return [Design("group-sequential", n, h0[0], r1, h0[1], e1, looks, sp, fut, alpha, block)]


def wald_bound(pw: float, pl: float, alpha: float, target: float) -> float | None:
    """Wald's lower bound on the expected pairs under H1 of any test with one-sided size
    alpha/2 and power `target` (see the module docstring); None when H1 is a null law."""
    d = pw + pl
    if d <= 0 or pw == pl:
        return None
    t = pw / d
    kl = d * sum(x * math.log(2 * x) for x in (t, 1 - t) if x > 0)
    a, b = alpha / 2, 1 - target
    return ((1 - b) * math.log((1 - b) / a) + b * math.log(b / (1 - a))) / kl
