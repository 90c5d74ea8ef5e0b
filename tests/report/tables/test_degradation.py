"""Robustness as degradation in the report: the JSON rows (exact keys), the paper's Table II
recomputed independently, the paired path, Holm over the declared family, the wording
(never an overclaim), ring tasks left out, no conditions no section, html/md rendering."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.special import comb
from scipy.stats import fisher_exact

from evo0_eval.protocol.schema import Protocol
from evo0_eval.report.model_degradation import (
    DEGRADATION_KEYS,
    INTERACTION_KEYS,
    InteractionRow,
)
from evo0_eval.report.tables.build import Part, build_report
from evo0_eval.report.tables.degradation import sentence
from evo0_eval.report.tables.reference import load_reference
from evo0_eval.report.tables.reference_report import reference_report
from evo0_eval.report.tables.spec import table_info
from evo0_eval.stats import holm
from evo0_eval.store.reads.counts import CellCounts


@pytest.fixture(scope="module")
def paper():
    return reference_report(load_reference("evo0-paper"), rng=np.random.default_rng(0))


def _protocol(ring_task: bool = False, conditions: bool = True) -> Protocol:
    tasks = [{"id": "can", "title": "Can", "instruction": "shelve it", "trials": 20}]
    if ring_task:
        tasks.append(
            {
                "id": "ring",
                "title": "Ring",
                "instruction": "centre",
                "trials": 20,
                "score": {"kind": "rings", "max": 5},
            }
        )
    conds = [
        {"id": "base", "title": "Base"},
        {
            "id": "camera",
            "title": "Camera tilt",
            "levels": [
                {"id": "up", "title": "10 degrees up", "magnitude": 10, "unit": "deg"},
                {"id": "down", "title": "10 degrees down", "magnitude": -10, "unit": "deg"},
            ],
        },
    ]
    return Protocol.model_validate(
        {
            "name": "deg",
            "version": "1",
            "policies": {"baseline": "pi0", "compare": ["evo0"]},
            "tasks": tasks,
            "conditions": conds if conditions else [],
        }
    )


def _report(counts: dict, protocol: Protocol | None = None, pairs: dict | None = None):
    """counts: (condition, level) -> (evo0 k, pi0 k) of 20 trials in task `can`."""
    protocol = protocol or _protocol()
    cc = {}
    for (cond, level), (k1, k0) in counts.items():
        for policy, k in (("evo0", k1), ("pi0", k0)):
            cc[("can", cond, level, policy)] = CellCounts(
                1, "can", cond, level, policy, n=20, successes=k
            )
    if any(t.id == "ring" for t in protocol.tasks):
        for cond, level in counts:
            for policy in ("evo0", "pi0"):
                cc[("ring", cond, level, policy)] = CellCounts(
                    1, "ring", cond, level, policy, n=20, ring_hist={5: 10, 2: 10}
                )
    part = Part(table_info(protocol, protocol.name, 1), cc, pairs=pairs or {})
    return build_report([part], rng=np.random.default_rng(0))


STRONG = {("base", "base"): (16, 16), ("camera", "up"): (16, 2), ("camera", "down"): (15, 3)}


def test_json_rows_have_the_contract_keys_in_order(paper):
    data = paper.to_dict()
    deg, inter = data["degradation"], data["interaction"]
    assert all(list(r)[: len(DEGRADATION_KEYS)] == list(DEGRADATION_KEYS) for r in deg)
    assert all(list(r)[: len(INTERACTION_KEYS)] == list(INTERACTION_KEYS) for r in inter)
    # Table II: 10 disturbed levels, 3 families of 2+ levels pooled; two policies, one test
    assert len(inter) == 13 and len(deg) == 26
    camera = next(r for r in inter if r["condition"] == "camera" and r["level"] is None)
    assert (camera["compared"], camera["reference"]) == ("evo0", "pi0")
    assert camera["diff_in_drop"] == pytest.approx(0.20 - 0.35)
    drops = {(r["policy"], r["level"]): r for r in deg if r["condition"] == "camera"}
    assert drops[("pi0", None)]["drop"] == pytest.approx(0.35)
    assert drops[("evo0", "tilt_up_10deg")]["drop"] == pytest.approx(0.10)
    assert drops[("pi0", None)]["drop_ci_low"] < 0.35 < drops[("pi0", None)]["drop_ci_high"]


def _own_pooled_p(base, levels) -> float:
    """Independent recomputation (own code, scipy's comb): enumerate every split of each
    cell's successes between the policies with the compared policy's total fixed, weight
    by the hypergeometric numerators, two-sided by the probability method."""
    cells = [base, *levels]
    t_a = sum(c[0] for c in cells)
    law: dict[int, float] = {}
    for xs in itertools.product(*[range(c[1] + 1) for c in cells]):
        if sum(xs) != t_a:
            continue
        w = 1.0
        for x, (ka, na, kb, nb) in zip(xs, cells):
            w *= comb(na, x, exact=True) * comb(nb, ka + kb - x, exact=True)
        law[xs[0]] = law.get(xs[0], 0.0) + w
    total = sum(law.values())
    obs = law[base[0]]
    return sum(w for w in law.values() if w <= obs * (1 + 1e-7)) / total


def test_paper_camera_family_recomputed_independently(paper):
    """Table II, camera viewpoint pooled over its two tilts (evo0 vs pi0, n 10 assumed)."""
    row = next(r for r in paper.interaction if r.condition == "camera" and r.level is None)
    mine = _own_pooled_p((7, 10, 7, 10), [(6, 10, 4, 10), (4, 10, 3, 10)])
    assert abs(row.p - mine) < 1e-6
    height = next(r for r in paper.interaction if r.level == "up_10mm")
    assert abs(height.p - _own_pooled_p((7, 10, 7, 10), [(3, 10, 1, 10)])) < 1e-6


def test_holm_over_the_declared_family(paper):
    rows = [r for r in paper.interaction if r.table == "robustness"]
    assert [r.p_adjusted for r in rows] == holm([r.p for r in rows])
    assert {r.family for r in rows} == {13}
    # a one-level family has no pooled row (it would repeat its level row)
    assert not any(r.condition == "distractor" and r.level is None for r in rows)


def test_paper_wording_claims_nothing(paper):
    for r in paper.interaction:
        assert r.text.startswith("No evidence of a difference in degradation"), r.text
        assert "degraded less" not in r.text
    camera = next(r for r in paper.interaction if r.condition == "camera" and r.level is None)
    assert "drop 20 vs 35 points" in camera.text and "Evo-0 (Ours)" in camera.text


def test_strong_data_word_the_claim_with_the_adjusted_p():
    report = _report(STRONG)
    pooled = next(r for r in report.interaction if r.level is None)
    assert pooled.p_adjusted < 0.05 and pooled.direction == -1 and not pooled.paired
    assert pooled.text.startswith("evo0 degraded less than pi0 under Camera tilt (pooled")
    assert "drop 3 vs 68 points" in pooled.text and "odds scale" in pooled.text


def test_unadjusted_significance_alone_is_no_claim():
    """p < 0.05 before Holm but not after: 'no evidence', never 'degraded less'."""
    counts = {("base", "base"): (16, 16), ("camera", "up"): (15, 3), ("camera", "down"): (14, 13)}
    report = _report(counts)
    up = next(r for r in report.interaction if r.level == "up")
    assert up.p < 0.05 <= up.p_adjusted
    assert up.text.startswith("No evidence of a difference in degradation")


def _row(**kw) -> InteractionRow:
    base = dict(
        table="deg",
        task="can",
        condition="camera",
        level=None,
        compared="evo0",
        reference="pi0",
        diff_in_drop=-0.2,
        p=0.001,
        p_adjusted=0.003,
        test="t",
        paired=False,
        direction=-1,
        levels=2,
        family=3,
    )
    return InteractionRow(**{**base, **kw})


def test_sentence_needs_the_scales_to_agree():
    report = _report(STRONG)
    info = report.tables[0]
    drops = {(d.condition, d.level, d.policy, d.task): d for d in report.degradation}
    assert "degraded less" in sentence(_row(), info, drops, 0.05)
    # the odds-scale test says "more" while the points say "less": no claim either way
    odd = sentence(_row(direction=1), info, drops, 0.05)
    assert "no claim" in odd and "degraded" not in odd.split(":")[0]
    assert sentence(_row(p_adjusted=0.05), info, drops, 0.05).startswith("No evidence")
    more = sentence(_row(diff_in_drop=0.3, direction=1), info, drops, 0.05)
    assert more.startswith("evo0 degraded more than pi0")


def test_paired_design_uses_the_discordant_pairs():
    # (both, only evo0, only pi0, neither) per cell, from the same initial conditions
    pairs = {
        ("can", "base", "base", "evo0", "pi0"): (14, 2, 2, 2),
        ("can", "camera", "up", "evo0", "pi0"): (2, 14, 0, 4),
        ("can", "camera", "down", "evo0", "pi0"): (3, 12, 0, 5),
    }
    report = _report(STRONG, pairs=pairs)
    up = next(r for r in report.interaction if r.level == "up")
    pooled = next(r for r in report.interaction if r.level is None)
    assert up.paired and pooled.paired and "discordant pairs" in up.test
    assert up.p == pytest.approx(fisher_exact([[2, 2], [14, 0]]).pvalue, abs=1e-12)
    assert pooled.p == pytest.approx(fisher_exact([[2, 2], [26, 0]]).pvalue, abs=1e-12)
    # pairs missing for one cell: the whole row falls back to independent arms
    del pairs[("can", "camera", "down", "evo0", "pi0")]
    report = _report(STRONG, pairs=pairs)
    assert next(r for r in report.interaction if r.level == "up").paired
    assert not next(r for r in report.interaction if r.level is None).paired


def test_no_conditions_no_degradation_section():
    from evo0_eval.report.render.markdown import render_markdown

    protocol = _protocol(conditions=False)
    cc = {
        ("can", None, None, p): CellCounts(1, "can", None, None, p, n=12, successes=k)
        for p, k in (("evo0", 9), ("pi0", 4))
    }
    report = build_report([Part(table_info(protocol, "deg", 1), cc)], rng=np.random.default_rng(0))
    assert report.degradation == [] and report.interaction == []
    assert report.to_dict()["degradation"] == [] and report.to_dict()["interaction"] == []
    assert "degradation from" not in render_markdown(report)


def test_ring_task_left_out_with_a_note():
    report = _report(STRONG, protocol=_protocol(ring_task=True))
    assert {r.task for r in report.degradation} == {"can"}
    assert {r.task for r in report.interaction} == {"can"}
    assert any("task ring is ring-scored: left out" in n for n in report.notes)
    # two tasks: the wording names the task
    assert all(r.text.split(" under ")[1].startswith("can: ") for r in report.interaction)


def test_rendered_in_markdown_and_html_with_the_plot():
    from evo0_eval.report.render.html import render_html
    from evo0_eval.report.render.markdown import render_markdown
    from evo0_eval.report.render.plots import figures

    report = _report(STRONG)
    md = render_markdown(report)
    assert "### deg: degradation from base" in md
    assert "evo0 degraded less than pi0 under Camera tilt (pooled" in md
    figs = figures(report)
    names = [name for _, name, _ in figs]
    assert "drop" in names
    fig = next(f for _, name, f in figs if name == "drop")
    ax = fig.axes[0]
    assert len(ax.containers) == 2  # one errorbar series per policy
    html = render_html(report, figs)
    assert 'alt="deg drop"' in html and "degradation from base" in html


CAMPAIGN = """
name: deg-campaign
version: "1"
policies: {baseline: pi0, compare: [evo0]}
blinding: false
tasks:
  - {id: can, title: Can, instruction: shelve it, trials: 10}
conditions:
  - {id: base, title: Base}
  - id: camera
    title: Camera tilt
    levels:
      - {id: up, title: 10 degrees up, magnitude: 10, unit: deg}
      - {id: down, title: 10 degrees down, magnitude: -10, unit: deg}
"""
# successes per cell: evo0 at its first k initial conditions, pi0 at k shifted by 3, so
# some pairs are discordant
K = {"base": (8, 8), "up": (7, 2), "down": (6, 3)}


def _pairs_of(level: str) -> tuple[int, int]:
    """(only evo0, only pi0) over the 10 shared initial conditions, counted here."""
    ke, kp = K[level]
    e = [i < ke for i in range(10)]
    p = [(i + 3) % 10 < kp for i in range(10)]
    return sum(a and not b for a, b in zip(e, p)), sum(b and not a for a, b in zip(e, p))


def test_campaign_report_json_uses_the_recorded_pairs(tmp_path):
    """Through the operator's store and `report --format json`: the rows, paired, with the
    p of Fisher's test on the discordant pairs counted from the outcomes."""
    import json

    from evo0_eval.scoring import Outcome
    from tests.conftest import write
    from tests.report.conftest import invoke, record_all

    def outcome(t):
        ke, kp = K[t.level if t.condition == "camera" else "base"]
        if t.policy == "evo0":
            return Outcome(success=t.initial_index < ke)
        return Outcome(success=(t.initial_index + 3) % 10 < kp)

    db = str(tmp_path / "deg.db")
    record_all(db, write(tmp_path / "deg.yaml", CAMPAIGN), outcome)
    res = invoke("report", "--db", db, "--format", "json", "--out", "-")
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    rows = {r["level"]: r for r in data["interaction"]}
    assert set(rows) == {"up", "down", None} and all(r["paired"] for r in rows.values())
    base = _pairs_of("base")
    up, down = _pairs_of("up"), _pairs_of("down")
    assert rows["up"]["p"] == pytest.approx(fisher_exact([base, up]).pvalue, abs=1e-12)
    pooled = [up[0] + down[0], up[1] + down[1]]
    assert rows[None]["p"] == pytest.approx(fisher_exact([base, pooled]).pvalue, abs=1e-12)
    drops = {(r["policy"], r["level"]): r["drop"] for r in data["degradation"]}
    assert drops[("pi0", "up")] == pytest.approx(0.6) and drops[("evo0", None)] == pytest.approx(
        0.8 - 13 / 20
    )


def test_reference_show_json_has_the_rows():
    import json

    from tests.report.conftest import invoke

    res = invoke("reference", "show", "evo0-paper", "--format", "json", "--out", "-")
    assert res.returncode == 0, res.stderr
    data = json.loads(res.stdout)
    assert len(data["interaction"]) == 13 and len(data["degradation"]) == 26
    assert {r["table"] for r in data["interaction"]} == {"robustness"}


def test_an_instruction_level_is_a_disturbance_measured_from_the_base():
    """A paraphrase (`instruction:` on a level) gets drops and interaction tests against the
    base condition's cells, which keep the task's own words; the summary quotes the words."""
    from evo0_eval.report.tables.spec import protocol_summary

    protocol = Protocol.model_validate(
        {
            "name": "worded",
            "version": "1",
            "policies": {"baseline": "pi0", "compare": ["evo0"]},
            "tasks": [{"id": "can", "title": "Can", "instruction": "shelve it", "trials": 20}],
            "conditions": [
                {"id": "base", "title": "Base"},
                {
                    "id": "language",
                    "title": "Instruction",
                    "levels": [
                        {"id": "para", "title": "Paraphrase", "instruction": "put it up there"},
                        {"id": "zh", "title": "Chinese", "instruction": "把罐子放到架子上"},
                    ],
                },
            ],
        }
    )
    assert [c.instruction for c in protocol.cells()] == [
        "shelve it",
        "put it up there",
        "把罐子放到架子上",
    ]
    counts = {
        ("base", "base"): (18, 18),
        ("language", "para"): (17, 9),
        ("language", "zh"): (12, 2),
    }
    report = _report(counts, protocol)
    drops = {(r.policy, r.level): r.drop for r in report.degradation}
    assert drops[("pi0", "para")] == pytest.approx((18 - 9) / 20)
    assert drops[("evo0", "zh")] == pytest.approx((18 - 12) / 20)
    assert drops[("pi0", None)] == pytest.approx((18 - (9 + 2) / 2) / 20)
    rows = [r for r in report.interaction if r.condition == "language"]
    assert {r.level for r in rows} == {"para", "zh", None}
    levels = protocol_summary(protocol)["conditions"][1]["levels"]
    assert levels == ["Paraphrase: “put it up there”", "Chinese: “把罐子放到架子上”"]
