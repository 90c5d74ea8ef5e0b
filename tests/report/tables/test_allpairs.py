"""All-pairs report pieces from synthetic per-initial-condition outcomes: the ranking, its
letters and the pairwise rows in JSON, Markdown and HTML; the sweep trend and drop."""

from __future__ import annotations

import json

import numpy as np
import pytest

from evo0_eval.protocol.loader import load_protocol
from evo0_eval.report.render.data import render_json
from evo0_eval.report.render.html import render_html
from evo0_eval.report.render.markdown import render_markdown
from evo0_eval.report.tables.build import Part, build_report
from evo0_eval.report.tables.spec import table_info
from evo0_eval.store.reads.counts import CellCounts

PROTOCOL = """\
name: ap
version: "1"
policies: {baseline: pi0, compare: [evo0]}
sweeps: [{policy: evo0, parameter: replan_steps, values: [5, 10, 20]}]
analysis: {comparisons: all-pairs}
tasks:
  - {id: t, title: T, instruction: do, trials: 20}
"""
RATES = {
    "pi0": 0.5,
    "evo0[replan_steps=5]": 0.95,
    "evo0[replan_steps=10]": 0.9,
    "evo0[replan_steps=20]": 0.1,
}


def _report(tmp_path):
    path = tmp_path / "ap.yaml"
    path.write_text(PROTOCOL)
    protocol = load_protocol(path).protocol
    info = table_info(protocol, "ap", 1)
    rng = np.random.default_rng(5)
    blocks, counts, per_policy = [], {}, []
    for policy, rate in RATES.items():
        outcomes = [int(x) for x in rng.random(20) < rate]
        per_policy.append(outcomes)
        blocks += [("t", None, None, i, policy, 1, k) for i, k in enumerate(outcomes)]
        counts[("t", None, None, policy)] = CellCounts(
            1, "t", None, None, policy, n=20, successes=sum(outcomes)
        )
    patterns: dict[tuple[int, ...], int] = {}
    for pattern in zip(*per_policy):  # one block per initial condition, policies in order
        patterns[pattern] = patterns.get(pattern, 0) + 1
    part = Part(
        info=info,
        counts=counts,
        blocks=blocks,
        sweeps=tuple(protocol.sweeps),
        patterns={("t", None, None): patterns},
    )
    return build_report([part], rng=np.random.default_rng(0))


@pytest.mark.slow
def test_ranking_letters_and_pairs_in_json(tmp_path):
    d = json.loads(render_json(_report(tmp_path)))
    ranking = d["ranking"]
    assert [r["policy"] for r in ranking][-1] == "evo0[replan_steps=20]"
    assert {"policy", "strength", "ci_low", "ci_high", "letters"} <= set(ranking[0])
    for r in ranking:
        assert r["ci_low"] <= r["strength"] <= r["ci_high"]
    letters = {r["policy"]: r["letters"] for r in ranking}
    assert not set(letters["evo0[replan_steps=5]"]) & set(letters["evo0[replan_steps=20]"])
    assert len(d["pairwise"]) == 6
    assert all(p["p_adjusted"] >= p["p_value"] for p in d["pairwise"])
    (omni,) = d["omnibus"]  # one Cochran's Q, the report's per-cell one
    assert omni["blocks"] == 20 and omni["p_value"] < 0.05


@pytest.mark.slow
def test_sweep_trend_and_largest_drop(tmp_path):
    (row,) = _report(tmp_path).sweeps
    assert row.parameter == "replan_steps" and [p.value for p in row.points] == [5, 10, 20]
    assert row.trend_z < 0 and row.trend_p < 0.01
    assert row.drop_at == "20" and row.largest_drop > 0.5 and row.drop_p_holm < 0.01


@pytest.mark.slow
def test_markdown_and_html_show_ranking_and_sweep(tmp_path):
    report = _report(tmp_path)
    md = render_markdown(report)
    assert "ranking over 20 initial conditions" in md and "all pairwise comparisons" in md
    assert "parameter sweeps" in md and "Piepho 2004" in md
    html = render_html(report)
    assert "ap: ranking over 20 initial conditions" in html and "Letters" in html


def test_without_blocks_there_is_no_ranking():
    d = json.loads(render_json(build_report([], rng=np.random.default_rng(0))))
    assert d["ranking"] == [] and d["pairwise"] == [] and d["sweeps"] == []
