"""The stopping rules' statistics: exact calibration of the anytime threshold, type-I error
at most alpha by simulation, the Lan-DeMets boundaries, and the simulation agreeing with
the replay a campaign uses."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from evo0_eval.stats import sequential as sq
from evo0_eval.stats.sequential_sim import _anytime, _group_sequential, anytime_exact, simulate


def test_e_value_formula():
    assert math.isclose(math.exp(sq.log_e_value(6, 0)), 2**6 / 7)
    assert math.isclose(
        math.exp(sq.log_e_value(8, 1)), 2**9 * math.factorial(8) / math.factorial(10)
    )
    assert math.isclose(math.exp(sq.log_e_value(0, 0)), 1.0)


@pytest.mark.parametrize("n_max, approx", [(10, 9.14), (20, 9.31), (50, 10.31)])
def test_calibrated_threshold_reproduces_the_published_values(n_max, approx):
    """Calibrated at the worst-case discordance d = 1 (it was 5.69 / 9.25 at d = 1/2, whose
    size at d = 1 is 0.074 / 0.057: tests/stats/test_stopping_validity.py)."""
    c = sq.anytime_threshold(n_max, 0.05)
    assert abs(c - approx) < 0.01
    assert sq._crossing_probability(math.log(c), n_max) <= 0.05
    # tight: the next attainable value below c would exceed alpha
    grid = sq.log_e_grid(n_max)
    below = grid[np.isfinite(grid) & (grid < math.log(c) - 1e-9)].max()
    assert sq._crossing_probability(float(below), n_max) > 0.05


def test_crossing_probability_matches_brute_force():
    n, log_c = 8, math.log(4.0)
    total = 0.0
    for seq in itertools.product((1, -1, 0), repeat=n):  # win, loss, concordant
        prob = math.prod(0.25 if s else 0.5 for s in seq)
        w = np.cumsum([s > 0 for s in seq])
        l = np.cumsum([s < 0 for s in seq])
        if (sq.log_e_value(w, l) >= log_c - 1e-9).any():
            total += prob
    assert math.isclose(sq._crossing_probability(log_c, n, 0.5), total, rel_tol=1e-9)


@pytest.mark.parametrize("rule", ["anytime", "group-sequential"])
@pytest.mark.parametrize("n_max", [10, 20, 50])
@pytest.mark.parametrize("p", [0.1, 0.5, 0.9])
def test_type_one_error_is_at_most_alpha(rule, n_max, p):
    reps, alpha = 4000, 0.05
    sim = simulate(p, p, n_max, rule=rule, reps=reps, seed=n_max + int(10 * p))
    assert sim.reject_rate <= alpha + 3 * math.sqrt(alpha * (1 - alpha) / reps)


@pytest.mark.parametrize("n_max", [10, 20, 50])
def test_exact_type_one_error_is_at_most_alpha(n_max):
    for p in (0.1, 0.3, 0.5, 0.7, 0.9):
        assert anytime_exact(p, p, n_max)[0] <= 0.05


def test_exact_and_simulated_agree_and_power_grows():
    rej, pairs = anytime_exact(0.3, 0.8, 20)
    sim = simulate(0.3, 0.8, 20, reps=20000, seed=5)
    assert abs(sim.reject_rate - rej) < 0.02 and abs(sim.mean_pairs - pairs) < 0.3
    assert rej > 0.7 and pairs < 15
    assert anytime_exact(0.3, 0.8, 50)[0] > rej


def test_futility_when_the_threshold_is_out_of_reach():
    look = sq.anytime_look(5, 5, 18, 20, 0.05)
    assert look.state == "futile"
    assert sq.anytime_look(5, 0, 5, 20, 0.05).state == "continue"
    done = sq.anytime_look(9, 1, 12, 20, 0.05)  # 8 vs 1 (E 5.69) decided at d = 1/2 only
    assert done.state == "decided" and done.direction == 1 and done.p_value <= 0.05
    assert sq.anytime_look(8, 1, 12, 20, 0.05).state == "continue"
    assert sq.anytime_look(1, 9, 12, 20, 0.05).direction == -1


def test_a_tied_sequence_never_decides():
    assert sq.run_anytime([0] * 20, 20, 0.05).state == "futile"
    assert sq.run_anytime([1, -1] * 10, 20, 0.05).state in ("futile", "n_max")


def test_lan_demets_boundaries():
    from scipy.stats import norm

    of = sq.gs_boundaries((0.5, 1.0), 0.05, "obrien-fleming")
    assert math.isclose(of[0], norm.isf(sq.spent(0.5, 0.05, "obrien-fleming") / 2), rel_tol=1e-4)
    assert 1.96 < of[1] < 2.0
    pk = sq.gs_boundaries((0.5, 1.0), 0.05, "pocock")
    assert abs(pk[0] - 2.157) < 0.01 and abs(pk[1] - 2.201) < 0.01
    assert math.isclose(sq.spent(1.0, 0.05, "pocock"), 0.05)
    assert math.isclose(sq.spent(1.0, 0.05, "obrien-fleming"), 0.05)


def test_group_sequential_stop_has_adjusted_p_and_interval():
    look = sq.run_group_sequential([(0, 1)] * 20, 20, 0.05, (0.5, 1.0), "obrien-fleming")
    assert look.state == "decided" and look.pairs == 10 and look.direction == 1
    assert look.p_value <= 0.05 and look.ci[0] > 0
    tied = sq.run_group_sequential([(1, 1)] * 20, 20, 0.05, (0.5, 1.0), "pocock")
    assert tied.state in ("futile", "n_max") and tied.p_value > 0.05


@pytest.mark.parametrize("rule", ["anytime", "group-sequential"])
def test_simulation_replays_the_campaign_rule(rule):
    rng = np.random.default_rng(3)
    n = 20
    for _ in range(200):
        b = (rng.random(n) < 0.4).astype(int)
        c = (rng.random(n) < 0.7).astype(int)
        if rule == "anytime":
            look = sq.run_anytime(list(np.sign(c - b)), n, 0.05)
            rej, stop = _anytime(b[None], c[None], n, 0.05, True)
        else:
            look = sq.run_group_sequential(list(zip(b, c)), n, 0.05, (0.5, 1.0), "pocock")
            rej, stop = _group_sequential(b[None], c[None], n, 0.05, True, (0.5, 1.0), "pocock")
        assert (look.state == "decided") == bool(rej[0]) and look.pairs == stop[0]


def test_expected_pairs_for_plan_power():
    from evo0_eval.stats.sequential_sim import expected_pairs

    big = expected_pairs(0.3, 0.9, 20)
    none = expected_pairs(0.5, 0.5, 20, rule="group-sequential")
    assert big["pairs_saved"] > 5 and big["power"] > 0.9 and big["mean_pairs"] < 15
    assert none["power"] < 0.08 and none["pairs_saved"] < 1
    assert math.isclose(big["mean_pairs"] + big["pairs_saved"], 20)
