"""Robustness as degradation: each policy's drop from the base condition, and the test of
the policy x condition interaction ("A degrades less than B").

A drop is base rate minus disturbed rate (positive: the disturbance hurt), with the Newcombe
hybrid-score interval for a difference of two independent proportions (Newcombe 1998,
method 10; statsmodels' `confint_proportions_2indep(method="newcomb")`).

The interaction is tested on the log-odds scale, by an exact conditional test of the
policy x condition term of a logistic model (Cox 1970, *The Analysis of Binary Data*, ch. 4;
Mehta & Patel 1995, "Exact logistic regression", Stat. Med. 14:2143). Conditioning on the
sufficient statistics of every nuisance parameter leaves a null distribution free of them,
so the test's size is at most alpha whatever the success rates, the number of levels or
the counts (no large-sample approximation; small cells are the usual case here):

- **independent arms** (published counts, or no recorded pairs): logit p(policy, cell) =
  mu_cell + beta_policy + delta [compared, base]. Given each cell's total successes and the
  compared policy's total, the compared policy's base successes follow a product of
  hypergeometric weights. With one disturbed cell this is Zelen's exact test for equal odds
  ratios in two 2x2 tables (Zelen 1971, Biometrika 58:129);
- **paired design** (both policies run from the same initial condition in each cell):
  conditional logistic regression with a stratum per (initial condition, cell),
  logit = alpha_stratum + beta_policy + delta [compared, base]. Only discordant pairs carry
  information; given their number, the compared policy's wins are binomial with the
  matched-pair odds, and conditioning on its total wins gives Fisher's exact test on the
  2x2 table (base, disturbed) x (compared wins, reference wins) (Breslow & Day 1980,
  *Statistical Methods in Cancer Research I*, sec. 7.3 on comparing matched odds ratios).

Pooling a family (several levels against one base) keeps one interaction term for the
family, so its null is "no interaction at any level". Both p-values are two-sided by the
probability method (the outcomes no more likely than the observed one, as scipy's Fisher).
The scale matters: equal drops in points need not be equal drops in log-odds, so callers
word a direction only where the drop in points agrees with the test's direction.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass

RELATIVE_TIE = 1e-7
"""Outcomes within this relative distance of the observed probability count as 'as likely'
(as scipy's exact tests do), so floating point cannot drop the observed table itself."""

INDEPENDENT_TEST = "exact conditional logistic (policy x condition), independent arms"
PAIRED_TEST = "exact conditional logistic (policy x condition), discordant pairs (Fisher)"

Arms = tuple[int, int, int, int]
"""(compared successes, compared trials, reference successes, reference trials) of a cell."""

Wins = tuple[int, int]
"""Discordant pairs of a cell: (only the compared policy succeeded, only the reference)."""


@dataclass(frozen=True)
class Interaction:
    """One interaction test. `direction` is -1 when the compared policy degrades less than
    the reference on the test's (log-odds) scale, +1 when more, 0 when the data sit at the
    null's expectation or say nothing."""

    p_value: float
    direction: int
    observed: int
    expected: float
    test: str


def drop(
    k_base: int, n_base: int, k_dist: int, n_dist: int, alpha: float = 0.05
) -> tuple[float, float, float]:
    """(drop, low, high): base rate minus disturbed rate with its Newcombe interval; all
    nan when either cell has no trials."""
    if n_base == 0 or n_dist == 0:
        return (math.nan, math.nan, math.nan)
    from statsmodels.stats.proportion import confint_proportions_2indep

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # its unused odds ratio at k = n
        low, high = confint_proportions_2indep(
            k_base, n_base, k_dist, n_dist, method="newcomb", compare="diff", alpha=alpha
        )
    value = k_base / n_base - k_dist / n_dist
    # the interval holds the estimate (rounding can leave a bound 1e-16 short at 0 or 1)
    return (value, float(min(low, value)), float(max(high, value)))


def _cell_weights(k_a: int, n_a: int, k_b: int, n_b: int) -> dict[int, int]:
    """x -> C(n_a, x) C(n_b, s - x): the compared policy's successes in a cell given the
    cell's total s (the hypergeometric numerator, exact integers)."""
    s = k_a + k_b
    return {
        x: math.comb(n_a, x) * math.comb(n_b, s - x)
        for x in range(max(0, s - n_b), min(n_a, s) + 1)
    }


def _convolve(a: dict[int, int], b: dict[int, int]) -> dict[int, int]:
    out: dict[int, int] = {}
    for x, wx in a.items():
        for y, wy in b.items():
            out[x + y] = out.get(x + y, 0) + wx * wy
    return out


def _conditional_test(
    base: dict[int, int], disturbed: dict[int, int], observed: int, total: int, test: str
) -> Interaction:
    """The exact conditional p of `observed` (the compared policy's base count) given
    `total` (its count over base and disturbed): P(x) ~ base[x] * disturbed[total - x]."""
    weights = {x: w * disturbed.get(total - x, 0) for x, w in base.items()}
    weights = {x: w for x, w in weights.items() if w}
    norm = sum(weights.values())
    if len(weights) < 2:
        return Interaction(1.0, 0, observed, float(observed), f"{test}: no information")
    p_obs = weights[observed]
    # integers throughout: the tie rule is the only floating-point step
    tail = sum(w for w in weights.values() if w <= p_obs * (1 + RELATIVE_TIE))
    expected = sum(x * w for x, w in weights.items()) / norm
    gap = observed - expected
    direction = 0 if abs(gap) < 1e-9 else (1 if gap > 0 else -1)
    return Interaction(min(1.0, tail / norm), direction, observed, expected, test)


def interaction_independent(base: Arms, disturbed: Sequence[Arms]) -> Interaction:
    """Exact conditional test of the interaction from independent-arm counts: the base
    cell against one disturbed cell (Zelen's test) or a family of them (one common term)."""
    _check(base, *disturbed)
    dist: dict[int, int] = {0: 1}
    for cell in disturbed:
        dist = _convolve(dist, _cell_weights(*cell))
    total = base[0] + sum(c[0] for c in disturbed)
    return _conditional_test(_cell_weights(*base), dist, base[0], total, INDEPENDENT_TEST)


def interaction_paired(base: Wins, disturbed: Sequence[Wins]) -> Interaction:
    """Exact conditional test of the interaction from discordant pairs (the same initial
    condition run by both policies in a cell): Fisher's exact test of the compared policy's
    share of wins, base against the (pooled) disturbed cells."""
    for wins in (base, *disturbed):
        if min(wins) < 0:
            raise ValueError(f"negative pair counts {wins}")
    m_base = sum(base)
    m_dist = sum(sum(w) for w in disturbed)
    total = base[0] + sum(w[0] for w in disturbed)
    weights = {x: math.comb(m_base, x) for x in range(m_base + 1)}
    dist = {y: math.comb(m_dist, y) for y in range(m_dist + 1)}
    return _conditional_test(weights, dist, base[0], total, PAIRED_TEST)


def _check(*cells: Arms) -> None:
    for k_a, n_a, k_b, n_b in cells:
        if not (0 <= k_a <= n_a and 0 <= k_b <= n_b):
            raise ValueError(f"invalid counts {k_a}/{n_a}, {k_b}/{n_b}")
