"""Issue 12 §2-§3: the protocol's analysis block decides the family and the primary line;
wording cannot claim "better" unless the deciding test rejected."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from evo0_eval.protocol.loader import canonical_json
from evo0_eval.protocol.schema import Protocol
from evo0_eval.report import wording
from evo0_eval.report.render.data import render_json
from evo0_eval.report.render.html import render_html
from evo0_eval.report.render.latex import render_latex
from evo0_eval.report.render.markdown import render_markdown
from evo0_eval.report.tables.build import Part, build_report
from evo0_eval.report.tables.spec import table_info
from evo0_eval.store.reads.counts import CellCounts


def proto(analysis: dict | None = None, compare=("evo0",), trials=10, stages=False) -> Protocol:
    doc = {
        "name": "p",
        "version": "1",
        "policies": {"baseline": "pi0", "compare": list(compare)},
        "tasks": [
            {"id": "a", "title": "A", "instruction": "a", "trials": trials},
            {"id": "b", "title": "B", "instruction": "b", "trials": trials},
        ],
    }
    if stages:
        doc["tasks"][1]["score"] = {"kind": "stages", "stages": ["pick", "place"]}
    if analysis is not None:
        doc["analysis"] = analysis
    return Protocol.model_validate(doc)


def report_of(p: Protocol, counts: dict, seed: int = 0):
    cc = {}
    for (task, policy), (k, n) in counts.items():
        stages = (
            {0: ("pick", min(n, k + 1)), 1: ("place", k)}
            if task == "b" and any(c.kind == "stages" for c in table_info(p, "t", 1).columns)
            else {}
        )
        cc[(task, None, None, policy)] = CellCounts(
            1, task, None, None, policy, n=n, successes=k, stage_passes=stages
        )
    return build_report([Part(table_info(p, "t", 1), cc)], rng=np.random.default_rng(seed))


def test_analysis_block_is_typed_and_absent_block_keeps_the_hash():
    plain = proto()
    assert plain.analysis.primary == "pooled" and plain.analysis.family == "table"
    assert "analysis" not in json.loads(canonical_json(plain))  # old campaigns keep sha256
    custom = proto({"alpha": 0.01, "primary": [{"task": "a"}], "comparisons": "all-pairs"})
    assert custom.analysis.alpha == 0.01 and custom.analysis.primary[0].task == "a"
    assert json.loads(canonical_json(custom))["analysis"]["alpha"] == 0.01
    with pytest.raises(ValueError, match="names no cell"):
        proto({"primary": [{"task": "zz"}]})
    with pytest.raises(ValueError):
        proto({"family": "data"})


def test_default_primary_is_the_pooled_line_and_cells_are_secondary():
    r = report_of(
        proto(),
        {
            ("a", "pi0"): (2, 10),
            ("a", "evo0"): (9, 10),
            ("b", "pi0"): (3, 10),
            ("b", "evo0"): (8, 10),
        },
    )
    assert [p.role for p in r.pooled] == ["primary"]
    assert {c.role for c in r.comparisons} == {"secondary"}
    prim = [s for s in r.summary if s.scope.startswith("primary")]
    assert len(prim) == 1 and prim[0].verdict == "better"
    d = json.loads(render_json(r))
    assert d["summary"][0]["verdict"] in wording.VERDICTS
    assert {"table", "scope", "verdict", "text"} <= set(d["summary"][0])


def test_primary_cells_list_marks_only_those_cells():
    r = report_of(
        proto({"primary": [{"task": "b"}]}),
        {
            ("a", "pi0"): (2, 10),
            ("a", "evo0"): (9, 10),
            ("b", "pi0"): (3, 10),
            ("b", "evo0"): (8, 10),
        },
    )
    roles = {(c.task, c.role) for c in r.comparisons}
    assert roles == {("a", "secondary"), ("b", "primary")}
    assert r.pooled[0].role == "secondary"


def test_family_comes_from_the_protocol_not_the_data():
    """A planned cell left with n < 5 after invalid trials stays in the Holm family (p = 1),
    so invalidating trials cannot make the other claims easier to pass."""
    full = report_of(
        proto(),
        {
            ("a", "pi0"): (1, 10),
            ("a", "evo0"): (8, 10),
            ("b", "pi0"): (3, 10),
            ("b", "evo0"): (4, 10),
        },
    )
    thin = report_of(
        proto(),
        {
            ("a", "pi0"): (1, 10),
            ("a", "evo0"): (8, 10),
            ("b", "pi0"): (1, 3),
            ("b", "evo0"): (2, 4),
        },
    )
    assert full.tables[0].holm_family == thin.tables[0].holm_family
    a_full = next(c for c in full.comparisons if c.task == "a")
    a_thin = next(c for c in thin.comparisons if c.task == "a")
    assert a_thin.p_adjusted == pytest.approx(min(1.0, 2 * a_thin.p_value))  # family of 2
    assert a_full.p_adjusted == pytest.approx(min(1.0, 2 * a_full.p_value))
    assert "p = 1" in thin.tables[0].family_why


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.tuples(st.integers(0, 10), st.integers(0, 10)), min_size=4, max_size=4),
    st.lists(st.booleans(), min_size=4, max_size=4),
)
def test_holm_family_invariant_to_invalid_trials(ks, thin):
    """Property: however many trials end invalid, the family is every planned comparison."""
    counts, sizes = {}, [3 if t else 10 for t in thin]
    for (task, policy), (k, _), n in zip(
        [("a", "pi0"), ("a", "evo0"), ("b", "pi0"), ("b", "evo0")], ks, sizes
    ):
        counts[(task, policy)] = (min(k, n), n)
    r = report_of(proto(), counts)
    assert len(r.tables[0].holm_family) == 2
    for c in r.comparisons:
        assert (c.p_adjusted is None) == (c.p_value is None)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(st.integers(0, 12), min_size=8, max_size=8),
    st.sampled_from(["pooled", "cells"]),
    st.sampled_from(["baseline", "all-pairs"]),
)
def test_wording_never_says_better_unless_the_deciding_test_rejected(ks, primary, comps):
    """Property over random campaigns: every "better"/"worse" line is backed by a p below
    alpha (the pooled p, or a Holm-adjusted comparison p) in the stated direction."""
    p = proto({"primary": primary, "comparisons": comps}, compare=("evo0", "evo1"), trials=12)
    names = [("a", "pi0"), ("a", "evo0"), ("a", "evo1"), ("b", "pi0"), ("b", "evo0"), ("b", "evo1")]
    r = report_of(p, {key: (k, 12) for key, k in zip(names, ks)})
    alpha = p.analysis.alpha
    for line in r.summary:
        assert line.verdict in wording.VERDICTS
        if line.verdict not in ("better", "worse"):
            assert " is better" not in line.text and " is worse" not in line.text
        assert "no difference" not in line.text.lower()
    for c in r.comparisons:
        v = wording.comparison_sentence(r.tables[0], c, alpha)[0]
        if v == "better":
            assert c.p_adjusted < alpha and c.diff > 0
        else:
            assert c.p_adjusted is None or c.p_adjusted >= alpha or c.diff <= 0
    for row in r.pooled:
        v = next(s.verdict for s in r.summary if s.scope.endswith(f"pooled {row.policy}"))
        if v == "better":
            # direction: the pooled odds ratio, or the rate difference where it is infinite
            up = row.odds_ratio > 1 if row.odds_ratio is not None else row.diff > 0
            assert row.p_adjusted < alpha and up


def test_verdict_rule():
    assert wording.verdict(0.01, 0.2, 0.05) == "better"
    assert wording.verdict(0.01, -0.2, 0.05) == "worse"
    assert wording.verdict(0.05, 0.5, 0.05) == "not_resolved"
    assert wording.verdict(None, 0.5, 0.05) == "insufficient"


def test_not_resolved_says_what_the_cell_could_detect():
    r = report_of(
        proto({"primary": "cells"}),
        {
            ("a", "pi0"): (3, 15),
            ("a", "evo0"): (6, 15),
            ("b", "pi0"): (3, 15),
            ("b", "evo0"): (3, 15),
        },
    )
    line = next(
        s
        for s in r.summary
        if s.scope.startswith("primary")
        and "/a" not in s.scope
        and s.scope.split(": ")[1].startswith("a/")
    )
    assert line.verdict == "not_resolved"
    assert "could detect only a rise to 7" in line.text and "15 trials per arm" in line.text


def test_all_pairs_and_every_stage_are_compared():
    p = proto({"comparisons": "all-pairs"}, compare=("evo0", "evo1"), stages=True)
    r = report_of(p, {(t, q): (5, 10) for t in "ab" for q in ("pi0", "evo0", "evo1")})
    pairs = {(c.policy, c.baseline) for c in r.comparisons}
    assert pairs == {("evo0", "pi0"), ("evo1", "pi0"), ("evo1", "evo0")}
    assert {c.metric for c in r.comparisons if c.task == "b"} == {"pick", "place"}


def test_prob_better_hidden_below_min_n_and_marked_unadjusted():
    r = report_of(
        proto(),
        {
            ("a", "pi0"): (1, 4),
            ("a", "evo0"): (4, 4),
            ("b", "pi0"): (3, 10),
            ("b", "evo0"): (8, 10),
        },
    )
    by = {c.task: c for c in r.comparisons}
    assert by["a"].prob_better is None and by["b"].prob_better is not None
    assert by["b"].to_dict()["prob_better_adjusted"] is False
    assert "P(better), unadj." in render_markdown(r)


def test_summary_is_at_the_top_of_every_format():
    r = report_of(
        proto(),
        {
            ("a", "pi0"): (2, 10),
            ("a", "evo0"): (9, 10),
            ("b", "pi0"): (3, 10),
            ("b", "evo0"): (8, 10),
        },
    )
    md = render_markdown(r)
    assert md.index("## Summary") < md.index("## t")
    tex = render_latex(r)
    assert tex.startswith("% Summary (evo0-eval):") and "PRIMARY" in tex.split("\\documentclass")[0]
    html = render_html(r)
    assert html.index("<h2>Summary</h2>") < html.index("<section><h2>t</h2>")
    assert next(iter(json.loads(render_json(r)))) == "summary"


def test_mde_wording_at_a_ceiling_baseline_says_no_rise_is_detectable():
    from evo0_eval.report.wording import mde_text

    text = mde_text(1.0, 30, 0.05)
    assert "no rise above it is detectable" in text and "a fall to" in text, text
    assert "no rise at all" not in text
