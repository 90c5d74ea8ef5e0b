"""Execution summaries against an independent computation: type-7 quantiles from the sorted
values by hand, medians, totals, and None (not 0) where nothing was measured."""

from __future__ import annotations

import math

import numpy as np
import pytest

from evo0_eval.stats.execution import TrialExecution, latency_record, quantiles, summarize


def _type7(values: list[float], q: float) -> float:
    """Hyndman & Fan type 7, written out: h = (n - 1) q, interpolate between order stats."""
    xs = sorted(values)
    h = (len(xs) - 1) * q
    lo = math.floor(h)
    return xs[lo] + (h - lo) * (xs[min(lo + 1, len(xs) - 1)] - xs[lo])


@pytest.mark.parametrize("n", [1, 2, 3, 7, 20])
def test_quantiles_are_type_7(n):
    rng = np.random.default_rng(n)
    values = list(rng.exponential(30.0, n))
    got = quantiles(values, (25.0, 50.0, 95.0))
    assert got == pytest.approx([_type7(values, q) for q in (0.25, 0.5, 0.95)])


def test_a_cell_summary():
    recs = [
        TrialExecution(4.0, 10, 20.0, 40.0, 0),
        TrialExecution(6.0, 14, 22.0, 90.0, 3),
        TrialExecution(5.0, 12, 30.0, 50.0, None),
        TrialExecution(None, None, None, None, None),  # a trial no face measured
    ]
    s = summarize(recs)
    assert s.trials == 4 and s.duration_median_s == 5.0
    assert (s.duration_q1_s, s.duration_q3_s) == (
        _type7([4.0, 6.0, 5.0], 0.25),
        _type7([4.0, 6.0, 5.0], 0.75),
    )
    assert (s.calls_median, s.calls_total) == (12.0, 36)
    assert (s.p50_median_ms, s.p95_median_ms) == (22.0, 50.0)
    assert (s.clamps_total, s.clamped_trials) == (3, 1)
    empty = summarize([TrialExecution()])
    assert empty.trials == 1 and empty.duration_median_s is None and empty.clamps_total is None


def test_latency_record():
    assert latency_record([]) == {"policy_calls": 0}
    rec = latency_record([1.0, 2.0, 3.0, 10.0])
    assert rec["policy_calls"] == 4 and rec["latency_p50_ms"] == 2.5
    assert rec["latency_p95_ms"] == pytest.approx(_type7([1.0, 2.0, 3.0, 10.0], 0.95), abs=1e-3)
    with pytest.raises(ValueError):
        quantiles([])
