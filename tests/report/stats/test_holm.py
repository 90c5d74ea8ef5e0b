"""Holm's adjustment (written small in report.stats.common) against statsmodels'
`multipletests(method="holm")` as the independent reference: random families of every size up
to 12, ties, zeros, ones, and None/nan entries that must pass through untouched."""

from __future__ import annotations

import math
import random

import pytest
from statsmodels.stats.multitest import multipletests

from evo0_eval.report.stats.common import holm


@pytest.mark.parametrize("seed", range(40))
def test_matches_statsmodels_on_random_families(seed):
    rng = random.Random(seed)
    m = rng.randint(1, 12)
    pool = [0.0, 1.0, 0.05, 0.01]  # ties and the edges
    ps = [rng.choice(pool) if rng.random() < 0.3 else rng.random() ** 3 for _ in range(m)]
    assert holm(list(ps)) == pytest.approx(list(multipletests(ps, method="holm")[1]), abs=1e-15)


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
