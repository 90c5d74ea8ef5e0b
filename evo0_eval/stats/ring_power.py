"""A power model for ring-scored cells (issue 23 section 2): what `plan --power` and `plan
--design` say of a ring cell once the lab states each arm's ring distribution (a pilot, or the
reference data's mean through `binomial_rings`), instead of "no power model".

Two things are modelled, both by simulation with a fixed seed (no closed form exists for
either; the figures carry their Monte Carlo error, a few tenths of a percent of power at the
default replicates):

- the **fixed** design the report runs on a ring cell: Brunner–Munzel's two-sided test of the
  two arms' scores (`stats.rings.compare_rings`), scipy's implementation — its power at n per
  arm, and the smallest n reaching a target power;
- a **sequential** rule over pairs drawn from the coupled law (`sequential_exact.ring_joint`,
  independence by default): `betting` (the partial-credit e-process, `stats.betting`), or
  `anytime` on the sign of the ring difference — power, expected pairs under the stated
  laws (H1) and with both arms at the baseline law (H0), and the smallest n_max reaching a
  target power.

`binomial_rings(mean, top)` is the law the benches and `--ring-mean` use when only a mean is
published: ring ~ Binomial(top, mean / top), a stated assumption, not the data.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from functools import lru_cache
from typing import Any

RULES = ("betting", "anytime")  # the sequential rules that can stop a ring cell
FIXED_REPS = 2000  # simulated cells per fixed-design power
RULE_REPS = 4000  # simulated cells per sequential figure
N_CAP = 400  # the largest n (per arm, or pairs) searched
SIMULATED = "simulated ({reps} cells, seed {seed})"


def binomial_rings(mean: float, top: int) -> tuple[float, ...]:
    """P(ring = k), k = 0..top, for ring ~ Binomial(top, mean / top)."""
    from scipy.stats import binom

    if not 0 <= mean <= top:
        raise ValueError(f"a ring mean must be within 0..{top}, not {mean:g}")
    import numpy as np

    return tuple(float(p) for p in np.atleast_1d(binom.pmf(range(top + 1), top, mean / top)))


def ring_mean(probs: Any) -> float:
    return float(sum(k * p for k, p in enumerate(probs)))


@lru_cache(maxsize=256)
def fixed_power(
    base: tuple[float, ...],
    comp: tuple[float, ...],
    n: int,
    alpha: float,
    reps: int = FIXED_REPS,
    seed: int = 1,
) -> float:
    """P(the report's ring test rejects at alpha) with n scores per arm drawn from `base` and
    `comp`: Brunner–Munzel two-sided, vectorised; where it is undefined (no spread within the
    placements: e.g. complete separation) the report's permutation test answers, once per
    distinct pair of samples."""
    import warnings

    import numpy as np
    from scipy.stats import brunnermunzel

    rng = np.random.default_rng(seed)
    x = np.sort(rng.choice(len(base), size=(reps, n), p=np.asarray(base) / sum(base)), axis=1)
    y = np.sort(rng.choice(len(comp), size=(reps, n), p=np.asarray(comp) / sum(comp)), axis=1)
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        p = np.array(brunnermunzel(y, x, axis=1).pvalue, float)
    seen: dict[bytes, float] = {}
    for i in np.flatnonzero(~np.isfinite(p)):
        key = y[i].tobytes() + x[i].tobytes()
        if key not in seen:
            seen[key] = _undefined_p(y[i], x[i], seed)
        p[i] = seen[key]
    return float(np.mean(p <= alpha))


def _undefined_p(y: Any, x: Any, seed: int) -> float:
    """The report's p where Brunner–Munzel is undefined. Under complete separation (every
    score of one arm above every score of the other) only the two extreme splits reach the
    observed mean-rank difference: p = 2 / C(2n, n) where the report enumerates the splits,
    else its Monte Carlo floor 1 / (resamples + 1); anything else asks the report's test."""
    import math

    from evo0_eval.stats.rings import PERMUTATION_RESAMPLES, ring_p

    n, m = len(y), len(x)
    if y.min() > x.max() or x.min() > y.max():
        splits = math.comb(n + m, n)
        return 2 / splits if splits <= PERMUTATION_RESAMPLES else 1 / (PERMUTATION_RESAMPLES + 1)
    if y.min() == y.max() == x.min() == x.max():
        return 1.0
    import numpy as np

    return ring_p(y, x, np.random.default_rng(seed))[0]


def fixed_n(
    base: tuple[float, ...], comp: tuple[float, ...], target: float, alpha: float
) -> int | None:
    """The smallest n per arm whose simulated Brunner–Munzel power reaches `target` (None by
    N_CAP): a doubling then a bisection, each n with the same seed (common random numbers)."""
    return _smallest(lambda n: fixed_power(base, comp, n, alpha) >= target, 4)


def _smallest(ok: Any, lo: int, cap: int = N_CAP) -> int | None:
    """Smallest n in [lo, cap] with ok(n), assuming ok is monotone in n."""
    hi = lo
    while not ok(hi):
        if hi >= cap:
            return None
        lo, hi = hi + 1, min(cap, hi * 2)
    while lo < hi:
        mid = (lo + hi) // 2
        if ok(mid):
            hi = mid
        else:
            lo = mid + 1
    return hi


@dataclass(frozen=True)
class RuleFigures:
    rule: str
    n_max: int
    alpha: float
    power: float
    size: float  # simulated reject rate with both arms at the baseline law
    ess_h1: float
    ess_h0: float
    method: str

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@lru_cache(maxsize=512)
def rule_figures(
    base: tuple[float, ...],
    comp: tuple[float, ...],
    n_max: int,
    rule: str,
    alpha: float,
    rho: float = 0.0,
    reps: int = RULE_REPS,
    seed: int = 1,
) -> RuleFigures:
    """Power, size and expected pairs of a sequential `rule` (betting or anytime) over pairs
    from the coupled ring law, simulated through the rule code a campaign replays."""
    from evo0_eval.stats.sequential_exact import ring_joint
    from evo0_eval.stats.sequential_sim import simulate

    h1 = simulate(
        0.0,
        0.0,
        n_max,
        rule=rule,
        alpha=alpha,
        reps=reps,
        seed=seed,
        joint=ring_joint(base, comp, rho),
    )
    h0 = simulate(
        0.0,
        0.0,
        n_max,
        rule=rule,
        alpha=alpha,
        reps=reps,
        seed=seed,
        joint=ring_joint(base, base, rho),
    )
    method = SIMULATED.format(reps=reps, seed=seed)
    return RuleFigures(
        rule, n_max, alpha, h1.reject_rate, h0.reject_rate, h1.mean_pairs, h0.mean_pairs, method
    )


def rule_n_max(
    base: tuple[float, ...],
    comp: tuple[float, ...],
    rule: str,
    target: float,
    alpha: float,
    rho: float = 0.0,
    reps: int = RULE_REPS,
    cap: int = N_CAP,
) -> RuleFigures | None:
    """The rule at the smallest n_max whose simulated power reaches `target` (None by
    `cap` pairs)."""
    n = _smallest(
        lambda m: rule_figures(base, comp, m, rule, alpha, rho, reps).power >= target, 4, cap
    )
    return None if n is None else rule_figures(base, comp, n, rule, alpha, rho, reps)


def ring_search(
    base: tuple[float, ...],
    comp: tuple[float, ...],
    target: float,
    alpha: float,
    objective: str = "h1",
    rho: float = 0.0,
) -> dict[str, Any]:
    """`plan --design` for a ring cell: the fixed Brunner–Munzel design at the target power
    and each sequential rule at its smallest n_max reaching it, as `stats.designs.Design`s
    (simulated figures); `recommended` is the best by `objective` (None when nothing reaches
    the target by N_CAP)."""
    from evo0_eval.stats.designs import Design

    n = fixed_n(base, comp, target, alpha)
    fixed = None
    if n is not None:
        pw = fixed_power(base, comp, n, alpha)
        fixed = Design("fixed", n, alpha, pw, float(n), float(n), alpha=alpha)
        fixed = _with_block(fixed, {"rule": "none"})
    designs = []
    for rule in RULES:
        f = rule_n_max(base, comp, rule, target, alpha, rho)
        if f is None:
            continue
        block = {"rule": rule, "n_max": f.n_max, "alpha": alpha, "futility": True}
        d = Design(rule, f.n_max, f.size, f.power, f.ess_h0, f.ess_h1, futility=True, alpha=alpha)
        designs.append(_with_block(d, block))
    best = min(designs, key=lambda d: (round(d.score(objective), 9), d.n_max), default=None)
    return {"fixed": fixed, "designs": designs, "recommended": best}


def _with_block(d: Any, block: dict[str, Any]) -> Any:
    from dataclasses import replace

    return replace(d, stopping=block)


def shifted(probs: tuple[float, ...], shift: float) -> tuple[float, ...]:
    """The law of min(max(ring + shift, 0), top) for a fractional shift: the mixture of the
    two integer shifts around it (its mean moves by `shift` unless the ends clip)."""
    import math

    top = len(probs) - 1
    lo = math.floor(shift)
    frac = shift - lo
    out = [0.0] * (top + 1)
    for k, p in enumerate(probs):
        for step, w in ((lo, 1 - frac), (lo + 1, frac)):
            if w > 0:
                out[min(max(k + step, 0), top)] += p * w
    return tuple(out)


def ring_row_figures(
    base: tuple[float, ...], comp: tuple[float, ...], n: int, alpha: float, target: float
) -> dict[str, Any]:
    """`plan --power`'s figures for one ring cell at n per arm: the fixed test's power and
    the n per arm it needs for `target`."""
    return {
        "power": fixed_power(base, comp, n, alpha),
        "n_for_target": fixed_n(base, comp, target, alpha),
        "mean_baseline": ring_mean(base),
        "mean_compared": ring_mean(comp),
        "method": "brunner-munzel two-sided, " + SIMULATED.format(reps=FIXED_REPS, seed=1),
    }
