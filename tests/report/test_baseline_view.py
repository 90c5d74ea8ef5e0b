"""`report --baseline` never redefines the PRIMARY comparison (issue 22 item 10): the
protocol's baseline stays the reference of the primary, the family and every verdict;
`--baseline X` adds comparisons vs X labelled exploratory (unadjusted, outside the family,
never a summary verdict)."""

from __future__ import annotations

import numpy as np

from evo0_eval.campaign import open_campaign
from evo0_eval.protocol import load_protocol
from evo0_eval.report.collect import collect_report
from evo0_eval.report.render.sections import comparison_grid
from evo0_eval.scoring import Outcome
from evo0_eval.store.reads.queries import ReportQueries
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import lookups, outcome_versions
from tests.conftest import write

PROTO = """\
name: view
version: 1
seed: 2
blinding: false
policies: {baseline: pi0, compare: [evo0, pi1]}
tasks:
  - {id: a, title: A, instruction: a, trials: 10}
  - {id: b, title: B, instruction: b, trials: 10}
"""
RATE = {"pi0": 2, "evo0": 9, "pi1": 8}


def _reports(tmp_path):
    store = open_store(str(tmp_path / "v.db"))
    camp = open_campaign(store, load_protocol(write(tmp_path / "v.yaml", PROTO)))
    with store.session() as s:
        for t in lookups.pending_trials(s, camp.id):
            outcome_versions.record_outcome(
                s, t, Outcome(success=t.initial_index < RATE[t.policy]), "ann"
            )
        source = ReportQueries(s)
        out = [
            collect_report(source, source.campaigns(None), baseline=b, rng=np.random.default_rng(0))
            for b in (None, "evo0")
        ]
    store.close()
    return out


def test_baseline_flag_adds_an_exploratory_view_and_keeps_the_primary(tmp_path):
    plain, view = _reports(tmp_path)
    # the PRIMARY (pooled) rows, the family and the summary are the protocol's, unchanged
    assert [(r.policy, r.baseline, r.p_value) for r in view.pooled] == [
        (r.policy, r.baseline, r.p_value) for r in plain.pooled
    ]
    assert {r.baseline for r in view.pooled} == {"pi0"}
    assert view.tables[0].baseline == "pi0" and view.tables[0].exploratory_baseline == "evo0"
    assert view.tables[0].holm_family == plain.tables[0].holm_family
    assert [(s.scope, s.verdict, s.text) for s in view.summary] == [
        (s.scope, s.verdict, s.text) for s in plain.summary
    ]
    planned = {(c.task, c.policy, c.baseline): c for c in plain.comparisons}
    for c in view.comparisons:
        key = (c.task, c.policy, c.baseline)
        if key in planned:
            assert (c.p_value, c.p_adjusted, c.role) == (
                planned[key].p_value,
                planned[key].p_adjusted,
                planned[key].role,
            )
        else:  # the added view: vs evo0, labelled, unadjusted, outside the family
            assert c.baseline == "evo0" and c.role == "exploratory"
            assert not c.in_family and c.p_adjusted is None and c.p_value is not None
    extra = {(c.task, c.policy) for c in view.comparisons if c.role == "exploratory"}
    assert extra == {("a", "pi0"), ("a", "pi1"), ("b", "pi0"), ("b", "pi1")}
    assert any("exploratory" in n and "PRIMARY comparison stays" in n for n in view.notes)
    grid = comparison_grid(view, view.tables[0])
    assert any("Exploratory (--baseline evo0)" in n for n in grid.notes)
    data = view.to_dict()
    assert data["tables"][0]["exploratory_baseline"] == "evo0"
    assert {c["role"] for c in data["comparisons"] if c["baseline"] == "evo0"} == {"exploratory"}
