"""Every statistic of the package, pure functions over counts and rates (numpy, scipy,
statsmodels); it imports nothing else of evo0_eval (an import contract says so).

- comparisons a report prints: `common` (shared types, Holm), `binary` (success rates),
  `rings` (ordinal ring scores, bootstrap), `rings_large` (ring scores from a histogram when a
  cell is too large to bootstrap), `equivalence`, `maxdrop` (a sweep's largest drop),
  `omnibus`, `ranking`;
- decisions before and during a campaign: `intervals`, `paired`, `power`, `region`
  (Boschloo rejection regions, the only I/O: their on-disk cache), `planning`, `sequential`
  (the stopping rules) and `sequential_sim` (their operating characteristics).

The names below are re-exported explicitly (no lazy module attribute), so `stats.wilson` and
`stats.compare_rings` read as before; the submodules import only `common`, never this package.
"""

from evo0_eval.stats.binary import (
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
from evo0_eval.stats.common import MIN_N, Comparison, holm, insufficient
from evo0_eval.stats.rings import compare_rings, one_sided_ring_drop, ring_mean_ci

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
