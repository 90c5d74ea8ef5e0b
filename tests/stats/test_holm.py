"""Holm's adjustment (written small in stats.common) against statsmodels'
`multipletests(method="holm")` as the independent reference: random families of every size up
to 12, ties, zeros, ones, and None/nan entries that must pass through untouched."""

from __future__ import annotations

import math
import random

import pytest
from statsmodels.stats.multitest import multipletests

from evo0_eval.stats.common import holm


def _families(count: int, seed: int = 0):
    rng = random.Random(seed)
    pool = [0.0, 1.0, 0.05, 0.01]  # ties and the edges
    for _ in range(count):
        m = rng.randint(1, 12)
        yield [rng.choice(pool) if rng.random() < 0.3 else rng.random() ** 3 for _ in range(m)]


def test_matches_statsmodels_on_random_families():
    # A few only: multipletests runs a full gc.collect() per call (why ours is written small).
    for ps in _families(12):
        ref = list(multipletests(ps, method="holm")[1])
        assert holm(list(ps)) == pytest.approx(ref, abs=1e-15), ps


def test_matches_the_definition_on_many_families():
    """Holm's adjusted p of the i-th hypothesis is the largest (m - j + 1) p_(j), capped at 1,
    over the ranks j up to its own: enumerated here, per hypothesis, from that definition."""
    for ps in _families(500, seed=1):
        m = len(ps)
        ranked = sorted(range(m), key=lambda i: ps[i])
        want = [0.0] * m
        for r, i in enumerate(ranked):
            want[i] = min(1.0, max((m - j) * ps[ranked[j]] for j in range(r + 1)))
        assert holm(list(ps)) == pytest.approx(want, abs=1e-15), ps


def test_none_and_nan_pass_through_and_do_not_join_the_family():
    ps = [0.01, None, 0.04, float("nan"), 0.03]
    out = holm(ps)
    ref = multipletests([0.01, 0.04, 0.03], method="holm")[1]
    assert out[1] is None and out[3] is None
    assert [out[0], out[2], out[4]] == pytest.approx(list(ref))
    assert holm([None, float("nan")]) == [None, None]
    assert not any(isinstance(x, float) and math.isnan(x) for x in out)


def test_out_of_range_p_is_refused():
    with pytest.raises(ValueError):
        holm([0.5, 1.5])
