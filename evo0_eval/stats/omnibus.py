"""Cochran's Q: the omnibus test of three or more policies on blocked binary data (each
initial condition run once by every policy), before any pairwise claim. From pattern counts
(how many blocks gave each success pattern), so the store never returns one row per trial."""

from __future__ import annotations

from dataclasses import dataclass

from evo0_eval.stats.common import MIN_N

COCHRAN_TEST = "cochran's q (chi-square approximation)"


@dataclass(frozen=True)
class OmnibusResult:
    blocks: int
    q: float | None
    p_value: float | None
    test: str


def cochran_q(patterns: dict[tuple[int, ...], int]) -> OmnibusResult:
    blocks = sum(patterns.values())
    if blocks < MIN_N:
        return OmnibusResult(blocks, None, None, f"insufficient blocks (n<{MIN_N})")
    informative = [p for p in patterns if 0 < sum(p) < len(p)]
    if not informative:
        return OmnibusResult(blocks, 0.0, 1.0, "no test: every block concordant (p = 1)")
    import numpy as np
    from statsmodels.stats.contingency_tables import cochrans_q

    x = np.repeat(np.array(list(patterns), dtype=float), list(patterns.values()), axis=0)
    res = cochrans_q(x)
    return OmnibusResult(
        blocks, float(res.statistic), float(min(max(res.pvalue, 0.0), 1.0)), COCHRAN_TEST
    )
