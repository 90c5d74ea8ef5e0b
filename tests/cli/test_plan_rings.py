"""`plan --power` and `plan --design` on ring cells (issue 23 section 2): from stated ring
laws (`--ring-probs` with `--ring-probs-compare` or `--ring-shift`) a ring cell gets a power
model — the fixed Brunner-Munzel test's simulated power, and each ring-stopping rule's
simulated power and expected pairs, checked against the betting rule's exact programme —
instead of "no power model"; bad laws are one located line."""

from __future__ import annotations

import json

import numpy as np
import pytest

from evo0_eval.protocol import load_protocol
from evo0_eval.stats import betting as bt
from evo0_eval.stats.ring_power import shifted
from evo0_eval.stats.sequential_exact import ring_joint
from tests.conftest import cli, write

PROTO = """\
name: rings
version: 1
seed: 5
policies: {{baseline: pi0, compare: [evo0]}}
{stopping}tasks:
  - {{id: ring, title: R, instruction: r, trials: 12, score: {{kind: rings, max: 5}}}}
"""
LOW, HIGH = "0.5,0.5,0,0,0,0", "0,0,0,0,0.5,0.5"  # rings 0-1 against 4-5: X in {3/5, 4/5, 1}


def _proto(tmp_path, stopping=""):
    return write(tmp_path / "r.yaml", PROTO.format(stopping=stopping))


def _plan(path, *args):
    r = cli("plan", str(path), *args, "--format", "json")
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_power_gives_a_ring_cell_its_fixed_test_and_its_rule_figures(tmp_path):
    path = _proto(tmp_path, "stopping: {rule: betting, n_max: 12}\n")
    (row,) = _plan(path, "--power", "--ring-probs", LOW, "--ring-probs-compare", HIGH)
    assert row["power_at_effect"] == 1.0 and row["n_for_effect"] <= 6  # disjoint rings
    assert "brunner-munzel" in row["method"] and "mean 0.50 -> 4.50" in row["note"]
    saved = row["expected_pairs"]
    values, probs = bt.difference_law(ring_joint([0.5, 0.5, 0, 0, 0, 0], [0, 0, 0, 0, 0.5, 0.5]))
    assert values == (0.6, 0.8, 1.0) and probs == pytest.approx((0.25, 0.5, 0.25))
    rej, _, mean = bt.exact_operating(values, probs, 12, 0.05)
    assert saved["rule"] == "betting" and saved["power"] == pytest.approx(rej, abs=0.02)
    assert saved["mean_pairs"] == pytest.approx(mean, abs=0.1)


def test_without_ring_laws_the_note_says_what_to_give(tmp_path):
    (row,) = _plan(_proto(tmp_path), "--power")
    assert row["power_at_effect"] is None and "--ring-probs" in row["note"]


def test_design_searches_ring_rules_and_writes_the_recommended_block(tmp_path):
    path = _proto(tmp_path)
    args = ("--design", "--ring-probs", LOW, "--ring-shift", "3.5")
    (row,) = _plan(path, *args)
    rec, fixed = row["recommended"], row["fixed"]
    assert rec["rule"] in ("betting", "anytime") and rec["power"] >= 0.8
    assert fixed["rule"] == "fixed" and fixed["power"] >= 0.8
    assert rec["stopping"] == {"rule": rec["rule"], "n_max": rec["n_max"], "alpha": 0.05,
                               "futility": True}  # fmt: skip
    r = cli("plan", str(path), *args, "--write")
    assert r.returncode == 0, r.stderr
    task = load_protocol(tmp_path / "r.v2.yaml").protocol.tasks[0]
    assert task.stopping.rule == rec["rule"] and task.trials >= rec["n_max"]


def test_a_shift_moves_the_mean_by_the_shift_unless_the_ends_clip():
    law = (0.1, 0.2, 0.4, 0.2, 0.1, 0.0)
    moved = shifted(law, 0.5)
    assert sum(moved) == pytest.approx(1)
    assert sum(k * p for k, p in enumerate(moved)) == pytest.approx(2.5)
    assert shifted((0, 0, 0, 0, 0.5, 0.5), 2)[5] == pytest.approx(1.0)


@pytest.mark.parametrize(
    "args, where",
    [
        (("--ring-probs", "0.5,0.5", "--ring-shift", "1"), "--ring-probs"),  # 2 rings, max 5
        (("--ring-shift", "1"), "--ring-shift"),
        (("--ring-probs", LOW), "--ring-probs"),
        (("--ring-probs", LOW, "--ring-probs-compare", "0.5,0.5"), "--ring-probs-compare"),
    ],
)
def test_bad_ring_laws_are_one_located_line(tmp_path, args, where):
    r = cli("plan", str(_proto(tmp_path)), "--power", *args)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 1 and len(lines) == 1, r.stderr
    assert lines[0].startswith(f"evo0-eval: error: {where}: ") and "Traceback" not in r.stderr


def test_the_fixed_power_follows_the_reports_test_where_brunner_munzel_is_undefined():
    # disjoint rings: always complete separation, where the report's permutation test gives
    # p = 2 / C(10, 5) = 0.0079 at 5 per arm (tests/stats/test_rings pins that test)
    from evo0_eval.stats.ring_power import fixed_power
    from evo0_eval.stats.rings import ring_p

    low, high = (0.5, 0.5, 0, 0, 0, 0), (0, 0, 0, 0, 0.5, 0.5)
    p = ring_p([4, 5, 5, 4, 4], [0, 1, 1, 0, 0], np.random.default_rng(1))[0]
    assert p == pytest.approx(2 / 252)
    assert fixed_power(low, high, 5, 0.01) == 1.0
    assert fixed_power(low, high, 5, 0.005) == 0.0


STAGED = """\
name: staged
version: 1
seed: 5
policies: {baseline: pi0, compare: [evo0]}
stopping: {rule: betting, n_max: 12}
tasks:
  - {id: s, title: S, instruction: s, trials: 12, score: {kind: stages, stages: [picked, placed]}}
"""


def test_power_gives_a_staged_betting_cell_the_partial_credit_of_its_stages(tmp_path):
    path = write(tmp_path / "s.yaml", STAGED)
    args = ("--power", "--stage-probs", "0.4,0.5,0.1", "--stage-probs-compare", "0,0.3,0.7")
    (row,) = [r for r in _plan(path, *args) if r["scope"] == "cell"]
    saved = row["expected_pairs"]
    law = ring_joint([0.4, 0.5, 0.1], [0, 0.3, 0.7])
    rej, _, mean = bt.exact_operating(*bt.difference_law(law), 12, 0.05)
    assert saved["score"] == "stages" and saved["p1"] == pytest.approx(0.7)
    assert saved["power"] == pytest.approx(rej, abs=0.02)
    assert saved["mean_pairs"] == pytest.approx(mean, abs=0.2)
    r = cli("plan", str(path), "--power", "--stage-probs", "0.5,0.5", "--stage-probs-compare",
            "0.5,0.5")  # fmt: skip
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 1 and len(lines) == 1, r.stderr
    assert lines[0].startswith("evo0-eval: error: --stage-probs: task 's' has 2 stages")
