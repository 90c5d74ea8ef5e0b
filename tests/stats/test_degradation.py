"""stats.degradation: the exact conditional interaction tests against independent
enumerations (scipy only), their size under the no-interaction null by exact computation,
and the drop's interval."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from scipy.special import expit
from scipy.stats import binom, fisher_exact, hypergeom

from evo0_eval.stats.degradation import drop, interaction_independent, interaction_paired


def brute_conditional_p(arms: list[tuple[int, int, int, int]]) -> float:
    """Own enumeration: every outcome of the 2 x L binomials with the observed sufficient
    statistics (each cell's total, the compared policy's total), weighted by binomial pmfs
    at an ARBITRARY null point (the conditional law must not depend on it), then the
    two-sided probability-method p of the compared policy's base count."""
    mu = np.linspace(-0.7, 0.9, len(arms))  # any cell effects
    beta = 0.4  # any policy effect, no interaction
    totals = [ka + kb for ka, _, kb, _ in arms]
    t_a = sum(a[0] for a in arms)
    law: dict[int, float] = {}
    ranges = [range(na + 1) for _, na, _, _ in arms]
    for xs in itertools.product(*ranges):
        if sum(xs) != t_a:
            continue
        w = 1.0
        for x, (_, na, _, nb), s, m in zip(xs, arms, totals, mu):
            y = s - x
            if not 0 <= y <= nb:
                w = 0.0
                break
            w *= binom.pmf(x, na, expit(m + beta)) * binom.pmf(y, nb, expit(m))
        if w:
            law[xs[0]] = law.get(xs[0], 0.0) + w
    norm = sum(law.values())
    probs = {x: w / norm for x, w in law.items()}
    observed = probs[arms[0][0]]
    return sum(p for p in probs.values() if p <= observed * (1 + 1e-7))


@pytest.mark.parametrize(
    "arms",
    [
        [(7, 10, 7, 10), (6, 10, 4, 10), (4, 10, 3, 10)],  # Table II camera, pooled
        [(7, 10, 7, 10), (7, 10, 2, 10)],  # Table II distractor
        [(9, 12, 3, 12), (2, 8, 6, 9)],
        [(5, 5, 0, 5), (0, 5, 5, 5)],
    ],
)
def test_independent_matches_own_enumeration(arms):
    got = interaction_independent(arms[0], arms[1:])
    assert got.p_value == pytest.approx(brute_conditional_p(arms), abs=1e-9)


def test_one_level_is_zelens_product_of_hypergeometrics():
    """One disturbed cell: P(x) ~ hypergeom(base) * hypergeom(disturbed, total - x)."""
    (ka, na, kb, nb), (kc, nc, kd, nd) = (9, 12, 3, 12), (2, 8, 6, 9)
    s0, s1, t = ka + kb, kc + kd, ka + kc
    xs = range(0, t + 1)
    w = np.array(
        [hypergeom.pmf(x, na + nb, na, s0) * hypergeom.pmf(t - x, nc + nd, nc, s1) for x in xs]
    )
    w /= w.sum()
    p = w[w <= w[ka] * (1 + 1e-7)].sum()
    assert interaction_independent((ka, na, kb, nb), [(kc, nc, kd, nd)]).p_value == pytest.approx(
        p, abs=1e-12
    )


@pytest.mark.parametrize(
    "table", [(3, 1, 0, 4), (5, 0, 1, 6), (2, 2, 2, 2), (0, 3, 4, 0), (1, 0, 0, 0)]
)
def test_paired_is_fishers_test_on_the_discordant_pairs(table):
    a, b, c, d = table
    got = interaction_paired((a, b), [(c, d)])
    assert got.p_value == pytest.approx(fisher_exact([[a, b], [c, d]]).pvalue, abs=1e-12)


def test_paired_pools_the_family_disturbed_cells():
    got = interaction_paired((6, 1), [(2, 3), (1, 4)])
    assert got.p_value == pytest.approx(fisher_exact([[6, 1], [3, 7]]).pvalue, abs=1e-12)
    assert got.direction == 1  # the compared policy wins more at base: it degrades more


def test_direction_follows_the_base_count():
    less = interaction_independent((5, 10, 9, 10), [(5, 10, 1, 10)])
    more = interaction_independent((9, 10, 5, 10), [(1, 10, 5, 10)])
    assert (less.direction, more.direction) == (-1, 1)


def test_no_information_is_p_one():
    res = interaction_independent((10, 10, 10, 10), [(10, 10, 10, 10)])
    assert res.p_value == 1.0 and res.direction == 0 and "no information" in res.test
    assert interaction_paired((0, 0), [(0, 0)]).p_value == 1.0


def test_bad_counts_are_refused():
    with pytest.raises(ValueError):
        interaction_independent((11, 10, 0, 10), [(0, 10, 0, 10)])
    with pytest.raises(ValueError):
        interaction_paired((-1, 0), [(0, 0)])


def _size_independent(ns: list[tuple[int, int]], probs: list[tuple[float, float]], alpha: float):
    """Exact type-I error: every outcome of the 2 x L binomials, its probability at `probs`
    and whether the test rejects (p-values cached by the sufficient statistics)."""

    p_by_key: dict[tuple, float] = {}

    def p_of(arms: tuple) -> float:
        # the p depends on the data only through the sufficient statistics and the base count
        key = (tuple(a[0] + a[2] for a in arms), sum(a[0] for a in arms), arms[0][0])
        if key not in p_by_key:
            p_by_key[key] = interaction_independent(arms[0], list(arms[1:])).p_value
        return p_by_key[key]

    size = 0.0
    pmfs = [
        (binom.pmf(np.arange(na + 1), na, pa), binom.pmf(np.arange(nb + 1), nb, pb))
        for (na, nb), (pa, pb) in zip(ns, probs)
    ]
    grids = [itertools.product(range(na + 1), range(nb + 1)) for na, nb in ns]
    for cells in itertools.product(*[list(g) for g in grids]):
        arms = tuple((x, na, y, nb) for (x, y), (na, nb) in zip(cells, ns))
        prob = math.prod(pa[x] * pb[y] for (x, y), (pa, pb) in zip(cells, pmfs))
        if p_of(arms) <= alpha:
            size += prob
    return size


def _null_probs(mu: list[float], beta: float) -> list[tuple[float, float]]:
    """Success rates with no policy x condition term: logit = mu_cell + beta [compared]."""
    return [(float(expit(m + beta)), float(expit(m))) for m in mu]


@pytest.mark.parametrize(
    ("ns", "mu", "beta"),
    [
        ([(6, 6), (6, 6)], [0.0, 0.0], 0.0),  # all 50 %
        ([(6, 6), (6, 6)], [0.0, -2.2], 2.2),  # 90 -> 50 % vs 50 -> 10 %
        ([(8, 8), (8, 8)], [1.5, -1.0], 0.8),
        ([(5, 5), (5, 5), (5, 5)], [1.0, 0.0, -1.5], -0.5),  # a pooled family of two
    ],
)
@pytest.mark.parametrize("alpha", [0.05, 0.10])
def test_independent_size_at_most_alpha_exactly(ns, mu, beta, alpha):
    assert _size_independent(ns, _null_probs(mu, beta), alpha) <= alpha + 1e-12


def _pair_law(p_a: np.ndarray, p_b: np.ndarray) -> np.ndarray:
    """law[a, b]: probability of a compared-only and b reference-only wins over the given
    initial conditions (each its own success rates; outcomes independent given them)."""
    m = len(p_a)
    law = np.zeros((m + 1, m + 1))
    law[0, 0] = 1.0
    for pa, pb in zip(p_a, p_b):
        win, lose = pa * (1 - pb), (1 - pa) * pb
        tie = 1 - win - lose
        new = law * tie
        new[1:, :] += law[:-1, :] * win
        new[:, 1:] += law[:, :-1] * lose
        law = new
    return law


@pytest.mark.parametrize("spread", [0.0, 1.5, 3.0])
@pytest.mark.parametrize("beta", [0.0, 1.2])
def test_paired_size_at_most_alpha_exactly(spread, beta):
    """The conditional logistic model with a stratum per initial condition and cell
    (heterogeneous difficulty), a policy effect and NO interaction: exact size over every
    discordant-pair outcome of a base cell and a disturbed cell of 8 pairs each."""
    rng = np.random.default_rng(7)
    law = []
    for shift in (0.0, -1.5):  # the disturbed cell is harder
        alpha_i = shift + spread * rng.standard_normal(8)
        law.append(_pair_law(expit(alpha_i + beta), expit(alpha_i)))
    alpha = 0.05
    size = 0.0
    for a0, b0, a1, b1 in itertools.product(range(9), repeat=4):
        prob = law[0][a0, b0] * law[1][a1, b1]
        if prob and interaction_paired((a0, b0), [(a1, b1)]).p_value <= alpha:
            size += prob
    assert size <= alpha + 1e-12


def test_drop_is_base_minus_disturbed_with_its_interval():
    value, low, high = drop(7, 10, 3, 10)
    assert value == pytest.approx(0.4)
    assert low < value < high and low >= -1 and high <= 1
    assert drop(10, 10, 0, 10)[0] == 1.0 and drop(10, 10, 0, 10)[2] <= 1.0
    assert all(math.isnan(x) for x in drop(0, 0, 3, 10))
