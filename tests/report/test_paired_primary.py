"""The primary analysis uses the pairing the design records (issue 22 item 9): when both
policies ran from the same initial conditions, the pooled primary is the stratified exact
McNemar over every cell's discordant pairs, with a paired (Tango) interval, and each cell's
paired test carries Tango's interval too. `analysis.paired` (auto | yes | no) chooses,
never the data's result. Checked against statsmodels' exact McNemar and scipy's binomtest,
and the exact test's size by enumeration."""

from __future__ import annotations

import numpy as np
import pytest

from evo0_eval.campaign import open_campaign
from evo0_eval.protocol import load_protocol
from evo0_eval.report.collect import collect_report
from evo0_eval.report.tables.build import Part, build_report
from evo0_eval.report.tables.spec import table_info
from evo0_eval.scoring import Outcome
from evo0_eval.stats import paired
from evo0_eval.store.reads.counts import CellCounts
from evo0_eval.store.reads.queries import ReportQueries
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import lookups, outcome_versions
from tests.conftest import cli, write

PROTO = """\
name: pairs
version: 1
seed: 4
blinding: false
policies: {{baseline: pi0, compare: [evo0]}}
{analysis}
tasks:
  - {{id: a, title: A, instruction: a, trials: 10}}
  - {{id: b, title: B, instruction: b, trials: 10}}
"""

# per task: (both succeed, only evo0, only pi0) initial conditions; the rest fail both
PATTERN = {"a": (3, 5, 0), "b": (2, 4, 1)}


def _outcome(t) -> Outcome:
    both, only1, only0 = PATTERN[t.task]
    i = t.initial_index
    if i < both:
        return Outcome(success=True)
    if i < both + only1:
        return Outcome(success=t.policy == "evo0")
    if i < both + only1 + only0:
        return Outcome(success=t.policy == "pi0")
    return Outcome(success=False)


def _report(tmp_path, analysis: str = ""):
    store = open_store(str(tmp_path / "p.db"))
    camp = open_campaign(
        store, load_protocol(write(tmp_path / "p.yaml", PROTO.format(analysis=analysis)))
    )
    with store.session() as s:
        for t in lookups.pending_trials(s, camp.id):
            outcome_versions.record_outcome(s, t, _outcome(t), "ann")
        source = ReportQueries(s)
        rep = collect_report(
            source, source.campaigns(None), baseline=None, rng=np.random.default_rng(0)
        )
    store.close()
    return rep


def test_paired_primary_is_the_stratified_exact_mcnemar(tmp_path):
    from scipy.stats import binomtest
    from statsmodels.stats.contingency_tables import mcnemar

    rep = _report(tmp_path)
    (pooled,) = rep.pooled
    b = sum(p[1] for p in PATTERN.values())  # 9 pairs only evo0 succeeded
    c = sum(p[2] for p in PATTERN.values())  # 1 pair only pi0 did
    n = 20
    exact = mcnemar([[5, b], [c, n - 5 - b - c]], exact=True).pvalue
    assert pooled.p_value == pytest.approx(exact, rel=1e-12)
    assert pooled.p_value == pytest.approx(binomtest(b, b + c, 0.5).pvalue, rel=1e-12)
    assert pooled.paired and pooled.pairs == n and pooled.test.startswith("stratified mcnemar")
    assert pooled.diff == pytest.approx((b - c) / n)
    low, high = paired.tango_interval(b, c, n)
    assert (pooled.diff_ci_low, pooled.diff_ci_high) == pytest.approx((low, high))
    assert pooled.odds_ratio == pytest.approx(b / c)  # matched-pairs Mantel-Haenszel
    # the CMH on the same counts (independent arms) is a different, unpaired answer
    from evo0_eval import stats

    strata = [(8, 10, 3, 10), (6, 10, 3, 10)]
    assert stats.pooled_stratified(strata).p_value != pytest.approx(pooled.p_value)
    # each cell: exact McNemar with Tango's interval
    for row in rep.comparisons:
        _both, only1, only0 = PATTERN[row.task]
        assert row.paired_p == pytest.approx(binomtest(only1, only1 + only0, 0.5).pvalue)
        want = paired.tango_interval(only1, only0, 10)
        assert (row.paired_ci_low, row.paired_ci_high) == pytest.approx(want)
    # the PRIMARY sentence cites the paired test and its interval
    (primary,) = [s for s in rep.summary if s.scope.startswith("primary")]
    assert primary.verdict == "better" and "stratified mcnemar" in primary.text
    assert "paired difference" in primary.text
    data = rep.to_dict()["pooled"][0]
    assert data["paired"] is True and data["diff_ci_low"] == pytest.approx(low)


def test_paired_no_keeps_the_unpaired_cmh(tmp_path):
    from evo0_eval import stats

    rep = _report(tmp_path, "analysis: {paired: no}")
    (pooled,) = rep.pooled
    strata = [(8, 10, 3, 10), (6, 10, 3, 10)]
    assert pooled.p_value == pytest.approx(stats.pooled_stratified(strata).p_value)
    assert not pooled.paired and pooled.test.startswith("cochran-mantel-haenszel")
    assert all(c.paired_p is None for c in rep.comparisons)


def _part(analysis: dict, **kw) -> Part:
    from evo0_eval.protocol.schema import Protocol

    p = Protocol.model_validate(
        {
            "name": "p",
            "version": "1",
            "policies": {"baseline": "pi0", "compare": ["evo0"]},
            "tasks": [{"id": "a", "title": "A", "instruction": "a", "trials": 10}],
            "analysis": analysis,
        }
    )
    counts = {
        ("a", None, None, "evo0"): CellCounts(1, "a", None, None, "evo0", n=10, successes=8),
        ("a", None, None, "pi0"): CellCounts(1, "a", None, None, "pi0", n=10, successes=3),
    }
    return Part(table_info(p, "t", 1), counts, **kw)


def test_the_protocol_chooses_paired_or_not_never_the_data():
    pairs = {("a", None, None, "evo0", "pi0"): (3, 5, 0, 2)}
    auto = build_report([_part({}, pairs=pairs)], rng=np.random.default_rng(0))
    assert auto.pooled[0].paired and auto.pooled[0].pairs == 10
    # no pairs recorded (published counts, an import without initial conditions): unpaired
    bare = build_report([_part({})], rng=np.random.default_rng(0))
    assert not bare.pooled[0].paired and bare.pooled[0].p_value is not None
    # `yes` never falls back to the unpaired test: without pairs the primary is untestable
    why = "the imported trials name no initial conditions"
    forced = build_report(
        [_part({"paired": "yes"}, unpaired_reason=why)], rng=np.random.default_rng(0)
    )
    (row,) = forced.pooled
    assert row.p_value is None and why in row.test and "analysis.paired: yes" in row.test
    (line,) = [s for s in forced.summary if s.scope.startswith("primary")]
    assert line.verdict == "insufficient"


def test_the_exact_paired_test_holds_its_size_by_enumeration():
    """Under H0 each discordant pair's direction is a fair coin whatever the cell, so the
    pooled test's size given m discordant pairs is exact: never above alpha, m = 1..80."""
    from scipy.stats import binom

    for m in range(1, 81):
        size = sum(
            binom.pmf(b, m, 0.5)
            for b in range(m + 1)
            if paired.compare_paired_strata([(b, m - b, 100)]).p_value <= 0.05
        )
        assert size <= 0.05 + 1e-12, m
    # splitting the same pairs over cells changes nothing (each pair is its own stratum)
    one = paired.compare_paired_strata([(9, 1, 20)])
    two = paired.compare_paired_strata([(5, 0, 10), (4, 1, 10)])
    assert (one.p_value, one.diff, one.diff_ci_low) == (two.p_value, two.diff, two.diff_ci_low)


@pytest.mark.parametrize(
    ("value", "ok"),
    [("yes", "yes"), ("no", "no"), ("auto", "auto"), ("off", "no"), ("'off'", "off")],
)
def test_analysis_paired_values(tmp_path, value, ok):
    """A bare YAML 1.1 yes/no/off is a boolean: taken as the word it was (off is no)."""
    text = PROTO.format(analysis=f"analysis: {{paired: {value}}}")
    assert load_protocol(write(tmp_path / "p.yaml", text)).protocol.analysis.paired == ok


def test_analysis_paired_rejects_other_values_in_one_line(tmp_path):
    path = write(tmp_path / "p.yaml", PROTO.format(analysis="analysis: {paired: maybe}"))
    res = cli("validate", str(path))
    assert res.returncode == 1 and "Traceback" not in res.stderr
    assert "paired" in res.stderr and "'yes'" in res.stderr
