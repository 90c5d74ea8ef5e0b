"""The betting rule (`stats.betting`, issue 23 section 2): the replay a campaign runs, its
vectorised simulation and its exact dynamic programme agree with each other and with an
independent enumeration of every outcome sequence; its size is at most alpha on the laws
that test a bounded-mean test hardest (every pair discordant, skewed two-point laws, many
ties, strong negative within-pair correlation). The full grid is
benches/bench_ordinal_validity.py (docs/ordinal-sequential.md)."""

from __future__ import annotations

import itertools
import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from evo0_eval.protocol.analysis_plan import Stopping
from evo0_eval.stats import betting as bt
from evo0_eval.stats.sequential_exact import binary_joint, ring_joint
from evo0_eval.stats.sequential_sim import simulate
from evo0_eval.stats.units import State, Unit, comparison_pairs, replay
from tests.conftest import cli

ALPHA = 0.05
UNIFORM = [1 / 6] * 6
REALISTIC = [0.30, 0.05, 0.10, 0.15, 0.20, 0.20]
REPS = 4000
# one-sided 3-sigma binomial margin on a simulated size: sqrt(0.05 * 0.95 / 4000) = 0.0034
MARGIN = 3 * math.sqrt(ALPHA * (1 - ALPHA) / REPS)


def _enumerate(values, probs, n_max, futility=True):
    """(P(reject), E[pairs]) over every sequence of n_max differences through run_betting."""
    reject = pairs = 0.0
    for seq in itertools.product(range(len(values)), repeat=n_max):
        prob = math.prod(probs[i] for i in seq)
        look = bt.run_betting([values[i] for i in seq], n_max, ALPHA, futility)
        reject += prob * (look.state == "decided")
        pairs += prob * look.pairs
    return reject, pairs


def test_the_replay_and_the_vectorised_simulation_decide_alike():
    rng = np.random.default_rng(3)
    x = rng.choice([-1, -0.4, 0, 0.2, 0.6, 1], size=(200, 25), p=[0.1, 0.1, 0.2, 0.2, 0.2, 0.2])
    for futility in (True, False):
        rej, stop, way = bt.simulate_betting(x, ALPHA, futility)
        for i in range(len(x)):
            look = bt.run_betting(list(x[i]), 25, ALPHA, futility)
            assert (look.state == "decided") == bool(rej[i]) and look.pairs == stop[i], i
            assert look.direction == way[i]
    assert rej.any()  # the check covers decided rows too


@pytest.mark.parametrize(
    "values, probs, n_max",
    [((-1.0, 0.0, 1.0), (0.4, 0.1, 0.5), 7), ((-0.25, 1.0), (0.8, 0.2), 10)],
)
def test_the_exact_programme_is_the_enumeration_of_every_sequence(values, probs, n_max):
    rej, _, mean = bt.exact_operating(values, probs, n_max, ALPHA)
    assert (rej, mean) == pytest.approx(_enumerate(values, probs, n_max), abs=1e-12)


@pytest.mark.parametrize(
    "values, probs",
    [
        ((-1.0, 1.0), (0.5, 0.5)),  # every pair discordant, full magnitude
        ((-1.0, 0.0, 1.0), (0.05, 0.9, 0.05)),  # 90 % ties
        ((-1.0, 0.25), (0.2, 0.8)),  # skewed two-point laws of mean 0
        ((-0.25, 1.0), (0.8, 0.2)),
        ((-0.2, 0.0, 0.2), (0.5, 0.0, 0.5)),  # small differences only
    ],
)
def test_exact_size_is_at_most_alpha_on_worst_case_mean_zero_laws(values, probs):
    for n_max in (10, 30, 60) if len(values) == 2 else (10, 30):
        rej, better, _ = bt.exact_operating(values, probs, n_max, ALPHA, futility=False)
        assert rej <= ALPHA and better <= ALPHA, (values, n_max, rej)


def test_a_wrong_direction_is_claimed_at_most_alpha():
    # E[X] = -0.05 < 0: claiming "better" needs the "+" half alone, a supermartingale here
    _, better, _ = bt.exact_operating((-1.0, 1.0), (0.525, 0.475), 60, ALPHA, futility=False)
    assert better <= ALPHA / 2


@pytest.mark.parametrize(
    "law",
    [
        ring_joint(UNIFORM, rho=-1.0),  # antitone rings: ties only where the rings meet
        ring_joint(REALISTIC, rho=-1.0),
        ring_joint(REALISTIC, rho=0.0),
        ring_joint([0.02, 0.02, 0.02, 0.02, 0.02, 0.9], rho=0.0),  # many ties
        binary_joint(0.5, 0.5, -1.0),  # every pair discordant
    ],
)
@pytest.mark.parametrize("n_max", [10, 60])
def test_simulated_size_is_at_most_alpha_plus_the_monte_carlo_margin(law, n_max):
    sim = simulate(0.0, 0.0, n_max, rule=bt.BETTING, alpha=ALPHA, reps=REPS, seed=7, joint=law)
    assert sim.reject_rate <= ALPHA + MARGIN


def test_simulation_matches_the_exact_figures():
    law = ring_joint(REALISTIC, [0.1, 0.05, 0.1, 0.15, 0.3, 0.3])
    values, probs = bt.difference_law(law)
    assert values == tuple(k / 5 for k in range(-5, 6)) and sum(probs) == pytest.approx(1)
    law2 = binary_joint(0.2, 0.667)
    rej, _, mean = bt.exact_operating(*bt.difference_law(law2), 30, ALPHA)
    sim = simulate(0.2, 0.667, 30, rule=bt.BETTING, alpha=ALPHA, reps=REPS, seed=3)
    assert abs(sim.reject_rate - rej) < 4 * math.sqrt(rej * (1 - rej) / REPS)
    assert abs(sim.mean_pairs - mean) < 0.5


def _row(cell, pair, policy, order, score=None, success=None, passed=None):
    return SimpleNamespace(
        cell=cell,
        pair=pair,
        policy=policy,
        order=order,
        score=score,
        success=success,
        stages_passed=passed,
    )


def test_pairs_carry_the_partial_credit_scaled_to_one():
    ring, staged, plain = ("ring", None, None), ("staged", None, None), ("bin", None, None)
    unit = Unit(
        "u",
        (ring, staged, plain),
        Stopping(rule="betting"),
        9,
        ALPHA,
        frozenset({ring}),
        ((ring, 5), (staged, 3)),
        frozenset({staged}),
    )
    assert unit.needs_stages
    rows = [
        _row(ring, 1, "pi0", 1, score=3), _row(ring, 1, "evo0", 2, score=5),
        _row(staged, 1, "pi0", 3, success=False, passed=1),
        _row(staged, 1, "evo0", 4, success=False, passed=2),
        _row(plain, 1, "pi0", 5, success=True), _row(plain, 1, "evo0", 6, success=False),
    ]  # fmt: skip
    pairs = comparison_pairs(rows, unit, "pi0", "evo0")
    assert [p[4] for p in pairs] == pytest.approx([0.4, 1 / 3, -1.0])
    assert [p[1] for p in pairs] == [1, 0, -1]  # the sign rules' view is unchanged
    look = replay(unit, pairs)
    assert look == bt.run_betting([0.4, 1 / 3, -1.0], 9, ALPHA)


def test_the_p_shown_beside_a_betting_decision_agrees_with_it():
    unit = Unit("u", (("t", None, None),), Stopping(rule="betting"), 16, ALPHA, frozenset())
    for k in range(1, 17):
        look = bt.run_betting([0.8] * k, k, ALPHA, futility=False)  # decided or n_max
        d = State(unit, "evo0", look, ()).payload("pi0")
        assert (d["state"] == "decided") == (d["p_value"] <= ALPHA)
        assert d["ville_p"] == d["p_value"] and d["method"] == bt.BETTING_METHOD


def test_stats_stopping_takes_the_betting_rule_for_rings():
    r = cli(
        "stats", "stopping", "--score", "rings", "--ring-probs", "0.2,0.2,0.2,0.2,0.1,0.1",
        "--ring-probs-compare", "0,0,0.1,0.2,0.3,0.4", "--n-max", "4", "--rule", "betting",
        "--reps", "2000", "--format", "json",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    law = ring_joint([0.2, 0.2, 0.2, 0.2, 0.1, 0.1], [0, 0, 0.1, 0.2, 0.3, 0.4])
    exact = bt.exact_operating(*bt.difference_law(law), 4, ALPHA)
    assert out["rule"] == "betting"
    assert out["exact_reject_rate"] == pytest.approx(exact[0])
    assert out["exact_mean_pairs"] == pytest.approx(exact[2])
