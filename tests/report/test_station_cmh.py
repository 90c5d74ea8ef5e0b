"""The station-stratified CMH (report/stations.py) against statsmodels' StratifiedTable."""

import numpy as np
import pytest
from statsmodels.stats.contingency_tables import StratifiedTable

from evo0_eval.report.stations import station_notes, station_strata
from evo0_eval.stats.binary import pooled_stratified

ROWS = [  # (station, policy, successes, scored)
    ("a", "evo0", 8, 10),
    ("a", "pi0", 4, 10),
    ("b", "evo0", 6, 9),
    ("b", "pi0", 5, 11),
    (None, "evo0", 3, 5),
    (None, "pi0", 1, 6),
    ("c", "evo0", 4, 4),
    ("c", "pi0", 2, 2),  # no failures: uninformative, dropped
]


def test_strata_follow_stations_and_match_statsmodels():
    names, strata = station_strata(ROWS, "pi0", "evo0")
    assert names == ["-", "a", "b", "c"]
    assert strata == [(3, 5, 1, 6), (8, 10, 4, 10), (6, 9, 5, 11), (4, 4, 2, 2)]
    tables = [
        np.array([[k1, n1 - k1], [k0, n0 - k0]], dtype=float) for k1, n1, k0, n0 in strata[:3]
    ]
    st = StratifiedTable(tables)
    got = pooled_stratified(strata)
    assert got.p_value == pytest.approx(st.test_null_odds(correction=True).pvalue, rel=1e-12)
    assert got.odds_ratio == pytest.approx(st.oddsratio_pooled, rel=1e-12)
    assert "3 of 4 strata informative" in got.test


class _Source:
    def station_outcomes(self, campaign_id):
        return ROWS


class _Info:
    name, baseline, policies, labels = "t", "pi0", ("pi0", "evo0"), {"pi0": "pi0", "evo0": "evo0"}


class _Camp:
    id = 1

    def __init__(self, stratify):
        self.protocol = type("P", (), {"analysis": type("A", (), {"stratify": stratify})()})()


def test_a_line_per_compared_policy_only_when_the_protocol_asks():
    assert station_notes(_Source(), [_Camp(None)], {1: _Info()}) == []
    (line,) = station_notes(_Source(), [_Camp("station")], {1: _Info()})
    p = pooled_stratified(station_strata(ROWS, "pi0", "evo0")[1]).p_value
    assert line.startswith("t: station-stratified CMH, evo0 vs pi0 (stations: -, a, b, c): ")
    assert f"p = {p:.4g}" in line
