"""Rank agreement between sim and real success rates over a set of policies.

MMRV follows SimplerEnv's definition (Li et al., "Evaluating Real-World Robot Manipulation
Policies in Simulation"): for each policy i, its rank violation against j counts when sim and
real disagree on the strict order of i and j (`(sim_i > sim_j) != (real_i > real_j)`, so a tie
on one side and an order on the other is a violation), weighted by the *real* margin
|real_i - real_j|; MMRV is the mean over policies of each policy's largest violation. Lower
is better; 0 means sim orders every pair as the real robot did. Arguments are always
(sim, real): the weights come from the second, so swapping them changes the answer.

Pearson, Spearman and Kendall come from scipy. A value that is not defined (too few
policies, or one side constant so a correlation is 0/0) is None with a reason, never NaN.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

MIN_POLICIES_MMRV = 2
MIN_POLICIES_CORRELATION = 3


@dataclass(frozen=True)
class RankAgreement:
    n_policies: int
    pearson: float | None
    mmrv: float | None
    spearman: float | None
    kendall: float | None
    undefined: tuple[str, ...] = ()  # one reason per undefined metric, e.g. "pearson: ..."


def mmrv(sim: Sequence[float], real: Sequence[float]) -> float | None:
    """Mean maximum rank violation (SimplerEnv); None with fewer than two policies."""
    _same_length(sim, real)
    n = len(sim)
    if n < MIN_POLICIES_MMRV:
        return None
    worst = []
    for i in range(n):
        violation = 0.0
        for j in range(n):
            if (sim[i] > sim[j]) != (real[i] > real[j]):
                violation = max(violation, abs(real[i] - real[j]))
        worst.append(violation)
    return math.fsum(worst) / n


def _same_length(sim: Sequence[float], real: Sequence[float]) -> None:
    if len(sim) != len(real):
        raise ValueError(f"sim has {len(sim)} policies, real {len(real)}")


def _correlation(
    name: str, sim: Sequence[float], real: Sequence[float]
) -> tuple[float | None, str | None]:
    """One scipy correlation coefficient, or None and why (too few points, a constant side)."""
    if len(sim) < MIN_POLICIES_CORRELATION:
        return None, (f"{name}: {len(sim)} policies (needs {MIN_POLICIES_CORRELATION})")
    if len(set(sim)) == 1 or len(set(real)) == 1:
        side = "sim" if len(set(sim)) == 1 else "real"
        return None, f"{name}: every policy has the same {side} success rate"
    from scipy import stats

    fns: dict[str, Callable[..., Any]] = {
        "pearson": stats.pearsonr,
        "spearman": stats.spearmanr,
        "kendall": stats.kendalltau,
    }
    fn = fns[name]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        value = float(fn(list(sim), list(real))[0])
    if not math.isfinite(value):
        return None, f"{name}: not defined for these rates"
    return value, None


def rank_agreement(sim: Sequence[float], real: Sequence[float]) -> RankAgreement:
    """All four agreement measures over policies, `sim[i]` and `real[i]` being policy i."""
    _same_length(sim, real)
    values: dict[str, float | None] = {}
    reasons: list[str] = []
    for name in ("pearson", "spearman", "kendall"):
        values[name], why = _correlation(name, sim, real)
        if why:
            reasons.append(why)
    violation = mmrv(sim, real)
    if violation is None:
        reasons.append(f"mmrv: {len(sim)} policies (needs {MIN_POLICIES_MMRV})")
    return RankAgreement(
        len(sim),
        values["pearson"],
        violation,
        values["spearman"],
        values["kendall"],
        tuple(reasons),
    )
