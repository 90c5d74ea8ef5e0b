"""The summary sentence of a sequentially stopped cell comes from the sequential result the
comparisons table shows, never from the fixed-n p (issues: joints item 6, valid decisions item 1).
The audit's repro: one binary cell, anytime, n_max 20, 5/20 vs 0/20 — the run says "not
resolved at n_max", the row says sequential p 0.0777; the summary said "evo0 is better"."""

from __future__ import annotations

import numpy as np

from evo0_eval import stopping
from evo0_eval.campaign import open_campaign
from evo0_eval.protocol import load_protocol
from evo0_eval.report.collect import collect_report
from evo0_eval.scoring import Outcome
from evo0_eval.store.reads import interim
from evo0_eval.store.reads.queries import ReportQueries
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import lookups, outcome_versions
from tests.conftest import write

PROTO = """\
name: seq
version: 1
seed: 5
blinding: false
policies: {baseline: pi0, compare: [evo0]}
stopping: {rule: anytime, n_max: 20}
tasks:
  - {id: pick, title: Pick, instruction: pick it, trials: 20}
"""


def _report(tmp_path):
    store = open_store(str(tmp_path / "s.db"))
    camp = open_campaign(store, load_protocol(write(tmp_path / "seq.yaml", PROTO)))
    with store.session() as s:
        for t in lookups.pending_trials(s, camp.id):
            if t.status != "pending":
                continue
            win = t.policy == "evo0" and t.initial_index < 5  # 5/20 vs 0/20
            outcome_versions.record_outcome(s, t, Outcome(success=win), "ann")
            stopping.settle(
                s,
                camp.id,
                camp.protocol,
                operator="ann",
                touched=((t.task, t.condition, t.level), t.pair),
            )
        (decision,) = interim.decisions(s, camp.id)
        source = ReportQueries(s)
        rep = collect_report(
            source, source.campaigns(None), baseline=None, rng=np.random.default_rng(0)
        )
    store.close()
    return decision, rep


def test_the_summary_uses_the_stopped_cells_sequential_p(tmp_path):
    decision, rep = _report(tmp_path)
    # futile under the anytime rule calibrated at d = 1 (threshold 9.31: 5 wins cannot reach
    # it once fewer than 7 pairs remain); not resolved at n_max under the d = 1/2 one
    assert decision["decision"] in ("not_resolved", "futile")
    (row,) = [c for c in rep.comparisons if c.metric == "success"]
    assert row.test.startswith("sequential anytime") and row.p_value == decision["p_value"]
    texts = [s.text for s in rep.summary]
    assert not any(s.verdict in ("better", "worse") for s in rep.summary), texts
    # The cell's sentence cites the row's test and adjusted p, not a Holm p of the fixed-n test.
    from evo0_eval.report.wording import comparison_sentence

    verdict, text = comparison_sentence(rep.tables[0], row, 0.05)
    assert verdict == "not_resolved"
    # the stopped cell's sequential p is its member of the Holm family (issue 22 item 6)
    assert f"sequential anytime p {row.p_value:.3g}, Holm p = {row.p_adjusted:.3g}" in text
    assert row.p_source == "sequential" and row.p_in_family == row.p_value
