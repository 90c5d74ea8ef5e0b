"""stats.agreement against an independent hand computation: Cohen's kappa (1960) and the
quadratic-weighted kappa (Cohen 1968) from their definitions, and the large-sample standard
error of the unweighted kappa (Fleiss, Cohen & Everitt 1969) from its formula, all written
here without statsmodels."""

from __future__ import annotations

import itertools
import math

import pytest
from scipy.stats import norm

from evo0_eval.stats.agreement import cohen_kappa, contingency


def hand_kappa(first, second, cats, weight=lambda i, j: 0.0 if i == j else 1.0):
    """1 - observed / expected weighted disagreement, over proportions."""
    n = len(first)
    idx = {c: i for i, c in enumerate(cats)}
    obs = exp = 0.0
    for i, j in itertools.product(range(len(cats)), repeat=2):
        p_ij = sum(1 for a, b in zip(first, second) if idx[a] == i and idx[b] == j) / n
        row = sum(1 for a in first if idx[a] == i) / n
        col = sum(1 for b in second if idx[b] == j) / n
        obs += weight(i, j) * p_ij
        exp += weight(i, j) * row * col
    return 1 - obs / exp


def hand_se(first, second, cats):
    """Fleiss, Cohen & Everitt (1969), eq. 13: the SE of unweighted kappa (not under H0)."""
    n = len(first)
    k = len(cats)
    idx = {c: i for i, c in enumerate(cats)}
    p = [[0.0] * k for _ in range(k)]
    for a, b in zip(first, second):
        p[idx[a]][idx[b]] += 1 / n
    row = [sum(p[i]) for i in range(k)]
    col = [sum(p[i][j] for i in range(k)) for j in range(k)]
    po = sum(p[i][i] for i in range(k))
    pe = sum(row[i] * col[i] for i in range(k))
    kap = (po - pe) / (1 - pe)
    a = sum(p[i][i] * (1 - (row[i] + col[i]) * (1 - kap)) ** 2 for i in range(k))
    b = (1 - kap) ** 2 * sum(
        p[i][j] * (col[i] + row[j]) ** 2 for i in range(k) for j in range(k) if i != j
    )
    c = (kap - pe * (1 - kap)) ** 2
    return math.sqrt((a + b - c) / ((1 - pe) ** 2 * n))


BINARY = (
    [True, True, False, False, True, True, False, True, True, False, True, False],
    [True, False, False, False, True, True, True, True, True, False, True, True],
)
RINGS = ([5, 4, 3, 0, 2, 5, 1, 4, 3, 3], [5, 3, 3, 1, 2, 4, 0, 4, 4, 3])


def test_cohens_kappa_equals_the_hand_computation_and_its_interval():
    first, second = BINARY
    got = cohen_kappa(first, second, (False, True))
    assert got.kappa == pytest.approx(hand_kappa(first, second, (False, True)), abs=1e-12)
    assert got.agreement == pytest.approx(9 / 12)
    half = norm.isf(0.025) * hand_se(first, second, (False, True))
    assert got.ci_low == pytest.approx(max(-1, got.kappa - half), abs=1e-9)
    assert got.ci_high == pytest.approx(min(1, got.kappa + half), abs=1e-9)
    narrower = cohen_kappa(first, second, (False, True), alpha=0.2)
    assert narrower.ci_high - narrower.ci_low < got.ci_high - got.ci_low


def test_quadratic_weighted_kappa_counts_distance_in_rings():
    first, second = RINGS
    cats = tuple(range(6))
    got = cohen_kappa(first, second, cats, weights="quadratic")
    want = hand_kappa(first, second, cats, weight=lambda i, j: (i - j) ** 2)
    assert got.kappa == pytest.approx(want, abs=1e-12)
    assert got.ci_low <= got.kappa <= got.ci_high
    # the categories are the rings 0..5, not the ranks of the rings used: an unused ring
    # in the middle changes the distances (and so the kappa) of a table without it
    sparse = cohen_kappa([0, 5, 5, 0], [0, 5, 0, 0], cats, weights="quadratic")
    ranks = cohen_kappa([0, 1, 1, 0], [0, 1, 0, 0], (0, 1), weights="quadratic")
    assert sparse.kappa == pytest.approx(
        hand_kappa([0, 5, 5, 0], [0, 5, 0, 0], cats, weight=lambda i, j: (i - j) ** 2)
    )
    assert ranks.kappa == pytest.approx(sparse.kappa)  # two categories: weights scale alike


def test_perfect_and_chance_agreement():
    assert cohen_kappa([1, 0, 1], [1, 0, 1], (0, 1)).kappa == pytest.approx(1.0)
    assert cohen_kappa([1, 1, 0, 0], [1, 0, 1, 0], (0, 1)).kappa == pytest.approx(0.0)


def test_undefined_kappa_is_none_with_a_reason_never_nan():
    same = cohen_kappa([True] * 4, [True] * 4, (False, True))
    assert same.kappa is None and same.agreement == 1.0 and "one same score" in same.undefined
    empty = cohen_kappa([], [], (False, True))
    assert empty.kappa is None and empty.n == 0 and empty.undefined


def test_the_contingency_table_refuses_an_unknown_score():
    assert contingency([0, 1], [1, 1], (0, 1)) == [[0, 1], [0, 1]]
    with pytest.raises(ValueError):
        contingency([0, 7], [0, 1], (0, 1))
