"""`stats.common`'s edges, each one a mutation test_holm lets through
(scripts/mutation_check.py): the minimum arm size, the count check's bounds and the result
type's immutability."""

from __future__ import annotations

import dataclasses

import pytest

from evo0_eval.stats import compare_binary
from evo0_eval.stats.common import MIN_N, Comparison, check_counts, insufficient


def test_five_trials_per_arm_is_the_least_that_gets_a_p_value():
    assert MIN_N == 5 and insufficient() == "insufficient trials (n<5)"
    assert compare_binary(5, 5, 0, 5).p_value is not None
    short = compare_binary(4, 4, 0, 5)
    assert short.p_value is None and short.test == insufficient()


def test_counts_from_zero_to_n_are_accepted_and_nothing_outside():
    for k, n in ((0, 0), (0, 5), (5, 5)):
        check_counts(k, n)
    for k, n in ((-1, 5), (6, 5)):
        with pytest.raises(ValueError, match="need 0 <= k <= n"):
            check_counts(k, n)


def test_a_comparison_is_immutable():
    c = Comparison(0.1, -0.2, 0.4, 0.5, "t")
    with pytest.raises(dataclasses.FrozenInstanceError):
        c.p_value = 0.01  # type: ignore[misc]  # the point: frozen refuses it
