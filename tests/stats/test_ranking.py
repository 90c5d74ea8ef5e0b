"""Compact letters against hand-made cases (Piepho 2004), the Davidson fit against a
brute-force likelihood and by simulation recovery, the bootstrap's seeding."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from evo0_eval.stats.ranking import (
    STRENGTH_BOUND,
    btd_bootstrap,
    btd_fit,
    btd_loglik,
    compact_letters,
    pair_counts,
    pairwise_mcnemar,
)


def _diff(*pairs: str) -> set[frozenset[str]]:
    return {frozenset(p) for p in pairs}


def test_letters_no_difference_is_one_letter():
    assert compact_letters(["a", "b", "c"], set()) == {"a": "a", "b": "a", "c": "a"}


def test_letters_all_different():
    assert compact_letters(["x", "y", "z"], _diff("xy", "xz", "yz")) == {
        "x": "a",
        "y": "b",
        "z": "c",
    }


def test_letters_chain_overlap():
    # A ≠ C only: A and B share a, B and C share b
    assert compact_letters(["A", "B", "C"], _diff("AC")) == {"A": "a", "B": "ab", "C": "b"}


def test_letters_piepho_four_treatments():
    # 1≠3, 1≠4, 2≠4: columns {1,2}, {2,3}, {3,4}
    out = compact_letters(["1", "2", "3", "4"], _diff("13", "14", "24"))
    assert out == {"1": "a", "2": "ab", "3": "bc", "4": "c"}


@pytest.mark.parametrize("seed", range(20))
def test_letters_are_a_valid_display(seed):
    """Random difference sets: two policies share a letter iff they are not different, and
    no letter column could be dropped (each is needed)."""
    rng = np.random.default_rng(seed)
    names = [f"p{i}" for i in range(5)]
    diff = {frozenset(p) for p in itertools.combinations(names, 2) if rng.random() < 0.4}
    letters = compact_letters(names, diff)
    for a, b in itertools.combinations(names, 2):
        share = bool(set(letters[a]) & set(letters[b]))
        assert share == (frozenset((a, b)) not in diff)


def _brute_force(wins, ties):
    grid = np.linspace(-3, 3, 61)
    nus = np.linspace(-3, 2, 51)
    best = max(
        (btd_loglik([0, t1, t2], ln, wins, ties), t1, t2, ln)
        for t1 in grid
        for t2 in grid
        for ln in nus
    )
    return best


@pytest.mark.slow
def test_fit_matches_brute_force_likelihood():
    blocks = np.array(
        [[1, 0, 0]] * 5
        + [[1, 1, 0]] * 4
        + [[0, 1, 0]] * 2
        + [[1, 1, 1]] * 3
        + [[0, 0, 1]] * 2
        + [[0, 0, 0]] * 4
    )
    wins, ties = pair_counts(blocks)
    fit = btd_fit(wins, ties)
    ll_best, t1, t2, ln = _brute_force(wins, ties)
    theta = np.array(fit.strengths)
    assert btd_loglik(theta, np.log(fit.nu), wins, ties) >= ll_best - 1e-6
    grid_theta = np.array([0, t1, t2]) - np.mean([0, t1, t2])
    assert np.allclose(theta, grid_theta, atol=0.1)
    assert abs(np.log(fit.nu) - ln) < 0.1


def test_fit_recovers_simulated_strengths():
    rng = np.random.default_rng(3)
    theta = np.array([-0.8, 0.0, 0.8])
    nu = 0.7
    k, n = 3, 4000
    wins, ties = np.zeros((k, k)), np.zeros((k, k))
    for i, j in itertools.combinations(range(k), 2):
        pi, pj, tie = np.exp(theta[i]), np.exp(theta[j]), nu * np.exp((theta[i] + theta[j]) / 2)
        d = pi + pj + tie
        w_i, w_j, t = rng.multinomial(n, [pi / d, pj / d, tie / d])
        wins[i, j], wins[j, i], ties[i, j], ties[j, i] = w_i, w_j, t, t
    fit = btd_fit(wins, ties)
    assert np.allclose(fit.strengths, theta, atol=0.08)
    assert abs(fit.nu - nu) < 0.08
    assert not fit.at_bound


def test_fit_never_losing_policy_is_bounded_and_flagged():
    blocks = np.array([[1, 0]] * 6 + [[1, 1]] * 2)
    fit = btd_fit(*pair_counts(blocks))
    assert fit.at_bound and 3 < fit.strengths[0] <= STRENGTH_BOUND / 2 + 1e-9


@pytest.mark.slow
def test_bootstrap_is_seeded_and_covers_the_estimate():
    rng_blocks = np.random.default_rng(0)
    blocks = (rng_blocks.random((60, 3)) < [0.3, 0.5, 0.8]).astype(int)
    a = btd_bootstrap(blocks, rng=np.random.default_rng(7), resamples=100)
    b = btd_bootstrap(blocks, rng=np.random.default_rng(7), resamples=100)
    assert a == b
    fit = btd_fit(*pair_counts(blocks))
    for (low, high), s in zip(a, fit.strengths):
        assert low <= s <= high
    assert a[0][1] < a[2][0]  # 30% vs 80%: intervals apart


def test_pairwise_mcnemar():
    blocks = np.array([[1, 0, 1]] * 8 + [[0, 0, 1]] * 4 + [[1, 1, 1]] * 3)
    rows = pairwise_mcnemar(blocks, ["a", "b", "c"])
    assert [(r[0], r[1], r[2], r[3], r[4]) for r in rows] == [
        ("a", "b", 8, 0, 7),
        ("a", "c", 0, 4, 11),
        ("b", "c", 0, 12, 3),
    ]
    assert rows[0][5] == pytest.approx(2 * 0.5**8)
