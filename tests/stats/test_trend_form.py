"""The sweep's trend test is Mantel's linear-by-linear statistic, (N - 1) r^2, which the report
now names as such: the Cochran-Armitage statistic (computed here from its textbook formula,
Agresti, Categorical Data Analysis, sec. 5.3.5) is N r^2, so the two differ by (N - 1) / N."""

from __future__ import annotations

import math

import pytest

from evo0_eval.report.model_multi import SweepPoint
from evo0_eval.report.tables.sweep import TREND_TEST, trend


def _cochran_armitage_z2(ks, ns, xs) -> float:
    n_total, k_total = sum(ns), sum(ks)
    p = k_total / n_total
    xbar = sum(n * x for n, x in zip(ns, xs, strict=True)) / n_total
    t = sum(k * (x - xbar) for k, x in zip(ks, xs, strict=True))
    var = p * (1 - p) * sum(n * (x - xbar) ** 2 for n, x in zip(ns, xs, strict=True))
    return t * t / var


def test_the_statistic_is_mantels_n_minus_1_form():
    ks, ns, xs = [9, 7, 4, 2], [10, 10, 10, 10], [15.0, 17.0, 20.0, 22.0]
    points = tuple(
        SweepPoint(
            policy="a", value=x, label=str(x), k=k, n=n, rate=k / n, ci_low=None, ci_high=None
        )
        for k, n, x in zip(ks, ns, xs, strict=True)
    )
    z, p = trend(points)
    assert z is not None and p is not None
    n_total = sum(ns)
    assert z * z == pytest.approx(_cochran_armitage_z2(ks, ns, xs) * (n_total - 1) / n_total)
    assert p == pytest.approx(math.erfc(abs(z) / math.sqrt(2)))
    assert "Mantel" in TREND_TEST
