import json
import warnings

import numpy as np
import pytest

from evo0_eval.stats import region
from tests.stats.brute import one_sided, two_sided_reject

SMALL_N = range(2, 13)


@pytest.fixture
def cache_home(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    region.clear_memory()
    yield tmp_path / "evo0-eval"
    region.clear_memory()


@pytest.mark.slow
@pytest.mark.parametrize("n", SMALL_N)
def test_one_sided_regions_are_monotone_and_mirror(n):
    """The properties the threshold search relies on, on every table of scipy's test."""
    less, greater = one_sided(n)
    for alpha in (0.01, 0.05, 0.1, 0.2):
        rej = 2 * less <= alpha
        # upper set in x2 for each x1 ...
        assert (np.diff(rej.astype(int), axis=1) >= 0).all()
        # ... whose threshold never decreases with x1
        t = [int(np.argmax(row)) if row.any() else n + 1 for row in rej]
        assert t == sorted(t)
    assert np.allclose(greater, less.T, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("n", SMALL_N)
@pytest.mark.parametrize("alpha", [0.05, 0.1])
def test_region_equals_scipy_on_every_table(n, alpha, cache_home):
    got = region.region_matrix(region.compute_thresholds(n, alpha))
    assert (got == two_sided_reject(n, alpha)).all()


def test_two_sided_is_twice_the_smaller_one_sided():
    """scipy's definition, which the region's `2 * p <= alpha` rule mirrors."""
    from scipy.stats import boschloo_exact

    n = 7
    less, greater = one_sided(n)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        for x1 in range(n + 1):
            for x2 in range(0, n + 1, 2):
                p = boschloo_exact([[x1, x2], [n - x1, n - x2]], alternative="two-sided").pvalue
                assert p == pytest.approx(min(1.0, 2 * min(less[x1, x2], greater[x1, x2])))


def test_cache_round_trip_and_reuse(cache_home, monkeypatch):
    t = region.thresholds(9, 0.05)
    files = list(cache_home.glob("boschloo-region-*-n9-*.json"))
    assert len(files) == 1
    doc = json.loads(files[0].read_text())
    assert doc["less"] == list(t) and doc["alpha"] == 0.05 and doc["scipy"]
    region.clear_memory()

    def boom(*a):
        raise AssertionError("recomputed despite a valid cache file")

    monkeypatch.setattr(region, "compute_thresholds", boom)
    assert region.thresholds(9, 0.05) == t  # read from disk
    assert region.thresholds(9, 0.05) == t  # from memory


@pytest.mark.parametrize(
    "garbage", ["{not json", '{"n": 9}', "[]", '{"n": 9, "alpha": 0.05, "scipy": "0", "less": [1]}']
)
def test_unreadable_cache_recomputes(cache_home, garbage):
    good = region.compute_thresholds(9, 0.05)
    region.thresholds(9, 0.05)
    path = next(cache_home.glob("*-n9-*.json"))
    path.write_text(garbage)
    region.clear_memory()
    assert region.thresholds(9, 0.05) == good
    assert json.loads(path.read_text())["less"] == list(good)  # rewritten


def test_unwritable_cache_is_not_an_error(tmp_path, monkeypatch):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    monkeypatch.setenv("XDG_CACHE_HOME", str(blocker))  # evo0-eval/ cannot be created under it
    region.clear_memory()
    assert region.thresholds(6, 0.05) == region.compute_thresholds(6, 0.05)
    region.clear_memory()


def test_cache_key_separates_alpha(cache_home):
    assert region.thresholds(10, 0.05) != region.thresholds(10, 0.2)
    assert len(list(cache_home.glob("*-n10-*.json"))) == 2


@pytest.mark.parametrize("n", [13, 20])
def test_mirrored_half_equals_searching_every_x1(n):
    full, lo = [], 0
    for x1 in range(n + 1):
        lo = region._threshold(x1, lo, n, 0.05)
        full.append(lo)
    assert region.compute_thresholds(n, 0.05) == tuple(full)


@pytest.mark.slow
def test_anti_diagonal_mirror_holds_in_scipy():
    """less(x1, x2) == less(n - x2, n - x1): swapping rows and columns, which _mirror uses."""
    for n in SMALL_N:
        less, _ = one_sided(n)
        assert np.allclose(less, less[::-1, ::-1].T, rtol=1e-12, atol=1e-15)
