"""Statistics over counts, every number from scipy/statsmodels: `common` (shared types, Holm),
`binary` (success rates), `rings` (ordinal ring scores, bootstrap) and `rings_large` (ring
scores from a histogram when a cell is too large to bootstrap).

The names below are re-exported explicitly (no lazy module attribute), so `stats.wilson` and
`stats.compare_rings` read as before; the submodules import only `common`, never this package.
"""

from evo0_eval.report.stats.binary import (
    ASYMPTOTIC_TEST,
    EXACT_MAX_N,
    EXACT_TEST,
    PooledResult,
    compare_binary,
    consistency,
    mcnemar_exact,
    newcombe_diff_ci,
    one_sided_drop,
    pooled_stratified,
    posterior_prob_better,
    wilson,
)
from evo0_eval.report.stats.common import MIN_N, Comparison, holm, insufficient
from evo0_eval.report.stats.rings import compare_rings, one_sided_ring_drop, ring_mean_ci

__all__ = [
    "ASYMPTOTIC_TEST",
    "EXACT_MAX_N",
    "EXACT_TEST",
    "MIN_N",
    "Comparison",
    "PooledResult",
    "compare_binary",
    "compare_rings",
    "consistency",
    "holm",
    "insufficient",
    "mcnemar_exact",
    "newcombe_diff_ci",
    "one_sided_drop",
    "one_sided_ring_drop",
    "pooled_stratified",
    "posterior_prob_better",
    "ring_mean_ci",
    "wilson",
]
