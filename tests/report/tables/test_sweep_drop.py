"""The sweep's "largest drop from the best value" accounts for choosing the best (issue 22,
item 10c): on a flat sweep its false-positive rate, enumerated over every outcome, is at most
alpha (the best-vs-each-other Holm rule had 0.104 at three values of 10 trials, p = 0.5)."""

from __future__ import annotations

import itertools
import math

import pytest
from scipy.stats import binom

from evo0_eval.report.model_multi import SweepPoint
from evo0_eval.report.tables.sweep import largest_drop


def _points(ks: tuple[int, ...], ns: tuple[int, ...]) -> tuple[SweepPoint, ...]:
    return tuple(
        SweepPoint(f"v{i}", i, str(i), k, n, k / n, None, None)
        for i, (k, n) in enumerate(zip(ks, ns))
    )


@pytest.mark.parametrize(("m", "n", "p"), [(3, 10, 0.5), (3, 8, 0.3)])
def test_flat_sweep_false_positive_rate_at_most_alpha(m: int, n: int, p: float) -> None:
    pmf = binom.pmf(range(n + 1), n, p)
    seen: dict[tuple[int, ...], float] = {}
    fpr = 0.0
    for ks in itertools.product(range(n + 1), repeat=m):
        key = tuple(sorted(ks))  # the p depends on the counts, not on their order
        if key not in seen:
            seen[key] = largest_drop(_points(key, (n,) * m))[3] or 1.0
        if seen[key] < 0.05:
            fpr += math.prod(pmf[k] for k in ks)
    assert fpr <= 0.05
    assert fpr > 0.005  # it can reject


def test_max_drop_p_is_the_permutation_distribution() -> None:
    """Against direct enumeration of the multivariate hypergeometric given the total."""
    from evo0_eval.stats.maxdrop import max_drop_p

    def brute(ks: list[int], ns: list[int]) -> float:
        rate = [k / n for k, n in zip(ks, ns)]
        r = max(rate) - min(rate)
        num = den = 0
        for a in itertools.product(*[range(n + 1) for n in ns]):
            if sum(a) != sum(ks):
                continue
            w = math.prod(math.comb(n, k) for k, n in zip(a, ns))
            den += w
            ra = [k / n for k, n in zip(a, ns)]
            num += w if max(ra) - min(ra) >= r - 1e-12 else 0
        return num / den

    for ks, ns in [([9, 5, 7], [10, 10, 10]), ([5, 1], [6, 7]), ([4, 6, 2, 5], [6, 8, 5, 7])]:
        assert max_drop_p(ks, ns) == pytest.approx(brute(ks, ns), abs=1e-12)


def test_a_real_drop_is_found_and_reported() -> None:
    best, drop, at, p, test = largest_drop(_points((18, 17, 4), (20, 20, 20)))
    assert (best, at) == ("0", "2") and drop == pytest.approx(0.7)
    assert p is not None and p < 1e-4 and "permutation" in test
