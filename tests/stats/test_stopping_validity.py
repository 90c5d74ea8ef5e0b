"""The stopping rules hold their size for every score kind and any within-pair dependence
(issue 22, items 2, 3 and 7): exact computations on a few settings of the audit's grid, each
checked against an independent enumeration through the replay a campaign runs. The full grid
is benches/bench_stopping_validity.py (docs/stopping-validity.md)."""

from __future__ import annotations

import itertools
import json
import math

import numpy as np
import pytest

from evo0_eval.protocol.analysis_plan import Stopping
from evo0_eval.stats import sequential as sq
from evo0_eval.stats.sequential_exact import (
    anytime_exact,
    binary_joint,
    gs_exact,
    gs_worst_case,
    rho_range,
    ring_joint,
    win_loss,
)
from evo0_eval.stats.units import State, Unit
from tests.conftest import cli

ALPHA = 0.05
UNIFORM = [1 / 6] * 6  # rings 0..5
REALISTIC = [0.30, 0.05, 0.10, 0.15, 0.20, 0.20]


def _size_by_enumeration(replay, n: int, d: float) -> float:
    """P_H0(the replay decides) over every sequence of n pair signs (win, loss, tie) with a
    discordant pair a fair coin and a tie with probability 1 - d: the campaign's own code."""
    total = 0.0
    for seq in itertools.product((1, -1, 0), repeat=n):
        prob = math.prod(d / 2 if s else 1 - d for s in seq)
        if prob and replay(list(seq)).state == "decided":
            total += prob
    return total


def _pairs(signs):
    return [(0, 1) if s > 0 else (1, 0) if s < 0 else (0, 0) for s in signs]


def test_anytime_holds_alpha_when_every_pair_is_discordant():
    # d = 1 (outcomes perfectly negatively associated, or rings that never tie): every one
    # of the 2^10 sign sequences through run_anytime. Calibrated at d = 1/2 the rule
    # rejected 0.102 of them; at d = 1 it is exact.
    size = (
        sum(
            sq.run_anytime(list(seq), 10, ALPHA).state == "decided"
            for seq in itertools.product((1, -1), repeat=10)
        )
        / 2**10
    )
    assert size <= ALPHA
    assert size == pytest.approx(anytime_exact(0.5, 0.5, 10, rho=-1.0)[0])
    for n_max in (20, 50):
        assert anytime_exact(0.5, 0.5, n_max, rho=-1.0)[0] <= ALPHA


@pytest.mark.parametrize("p", [0.02, 0.3, 0.5, 0.98])
def test_anytime_size_over_the_binary_grid(p):
    lo, _ = rho_range(p, p)
    for rho in (lo, -0.2 if lo < -0.2 else lo, 0.0, 0.5):
        for n_max in (10, 20, 50):
            assert anytime_exact(p, p, n_max, rho=rho)[0] <= ALPHA, (p, rho, n_max)


@pytest.mark.parametrize("probs", [UNIFORM, REALISTIC], ids=["uniform", "realistic"])
def test_ring_cells_sign_rule_holds_alpha_for_any_tie_rate(probs):
    for rho in (-1.0, 0.0, 0.5):
        law = ring_joint(probs, rho=rho)
        pw, pl = win_loss(law)
        assert pw == pytest.approx(pl)  # exchangeable under H0
        for n_max in (10, 20, 50):
            assert anytime_exact(0, 0, n_max, joint=law)[0] <= ALPHA, (rho, n_max)
    # the antitone coupling of uniform rings never ties (d = 1), the worst case
    assert sum(win_loss(ring_joint(UNIFORM, rho=-1.0))) == pytest.approx(1.0)


@pytest.mark.parametrize("d", [1.0, 5 / 6, 0.5])
def test_the_replayed_sign_rule_of_a_ring_cell_matches_the_exact_size(d):
    n = 8
    size = _size_by_enumeration(lambda s: sq.run_anytime(s, n, ALPHA), n, d)
    assert size <= ALPHA
    assert size == pytest.approx(anytime_exact(0, 0, n, joint=[[1 - d, d / 2], [d / 2, 0]])[0])


@pytest.mark.parametrize("spending", ["obrien-fleming", "pocock"])
def test_group_sequential_holds_alpha_when_outcomes_are_negatively_associated(spending):
    # rho = -1 at p = 0.5: every pair discordant. The unpaired two-proportion z of old
    # rejected 12-18 % of these sequences; the paired sign statistic with exact conditional
    # boundaries stays below alpha.
    n = 10
    size = (
        sum(
            sq.run_group_sequential(_pairs(seq), n, ALPHA, (0.5, 1.0), spending).state == "decided"
            for seq in itertools.product((1, -1), repeat=n)
        )
        / 2**n
    )
    assert size <= ALPHA
    assert size == pytest.approx(gs_exact(0.5, 0.5, n, spending=spending)[0])


@pytest.mark.parametrize("d", [1.0, 0.6])
def test_group_sequential_exact_matches_the_replay(d):
    n = 7
    for spending in ("obrien-fleming", "pocock"):
        size = _size_by_enumeration(
            lambda s, sp=spending: sq.run_group_sequential(_pairs(s), n, ALPHA, (0.5, 1.0), sp),
            n,
            d,
        )
        assert size == pytest.approx(gs_exact(d / 2, d / 2, n, spending=spending)[0], abs=1e-12)


@pytest.mark.parametrize("n_max", [10, 20, 50])
@pytest.mark.parametrize("spending", ["obrien-fleming", "pocock"])
def test_group_sequential_size_is_at_most_alpha_for_every_discordance_pattern(n_max, spending):
    worst, _ = gs_worst_case(n_max, ALPHA, (0.5, 1.0), spending)
    assert worst <= ALPHA
    if n_max <= 20:
        assert gs_worst_case(n_max, ALPHA, (0.25, 0.5, 0.75, 1.0), spending)[0] <= ALPHA


@pytest.mark.parametrize("p, rho", [(0.3, None), (0.5, -1.0), (0.5, 0.0), (0.98, None)])
def test_group_sequential_exact_size_on_the_binary_grid(p, rho):
    r = rho_range(p, p)[0] if rho is None else rho
    pw, pl = win_loss(binary_joint(p, p, r))
    for n_max in (10, 20, 50):
        for spending in ("obrien-fleming", "pocock"):
            assert gs_exact(pw, pl, n_max, spending=spending)[0] <= ALPHA


def _payload(look, n_max):
    unit = Unit(
        "pick", (("pick", None, None),), Stopping(rule="anytime"), n_max, ALPHA, frozenset()
    )
    return State(unit, "evo0", look, ()).payload("pi0")


@pytest.mark.parametrize("n_max", [10, 20, 50])
def test_the_p_shown_beside_an_anytime_decision_agrees_with_it(n_max):
    for w in range(n_max + 1):
        for l in range(n_max + 1 - w):
            look = sq.anytime_look(w, l, w + l, n_max, ALPHA, futility=False)
            decided = look.state == "decided"
            assert decided == (look.p_value is not None and look.p_value <= ALPHA), (w, l)
            if decided:
                d = _payload(look, n_max)
                assert d["p_value"] <= ALPHA
                assert d["ville_p"] is None or d["ville_p"] <= ALPHA, (w, l, d["ville_p"])


def test_ville_p_is_the_decisions_p_beyond_the_exact_range():
    n_max = sq.ANYTIME_EXACT_MAX + 1
    look = sq.run_anytime([1] * 10, n_max, ALPHA)
    d = _payload(look, n_max)
    assert look.state == "decided" and d["ville_p"] == d["p_value"] <= ALPHA


def test_group_sequential_p_agrees_with_its_decision():
    rng = np.random.default_rng(7)
    for _ in range(150):
        n = int(rng.choice([12, 20, 31]))
        signs = list(rng.choice([1, -1, 0], size=n, p=[0.45, 0.2, 0.35]))
        look = sq.run_group_sequential(_pairs(signs), n, ALPHA, (0.3, 0.6, 1.0), "pocock")
        if look.state == "decided":
            assert look.p_value <= ALPHA
        elif look.state == "n_max":
            assert look.p_value > ALPHA


# ------------------------------------------------------------------ `stats stopping`


def _stopping(*args):
    return cli("stats", "stopping", *args, "--format", "json")


def test_stats_stopping_rho_shows_the_size_at_negative_association():
    r = _stopping("--p1", "0.5", "--p2", "0.5", "--n-max", "10", "--rho", "-1", "--reps", "4000")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert {"reject_rate", "mean_pairs", "exact_reject_rate", "exact_mean_pairs"} <= set(doc)
    assert doc["rho"] == -1 and doc["exact_reject_rate"] <= ALPHA
    gs = _stopping(
        "--p1", "0.5", "--p2", "0.5", "--n-max", "10", "--rho", "-1", "--reps", "2000",
        "--rule", "group-sequential",
    )  # fmt: skip
    assert json.loads(gs.stdout)["exact_reject_rate"] <= ALPHA


def test_stats_stopping_rings():
    r = _stopping("--score", "rings", "--ring-probs", ",".join(map(str, REALISTIC)),
                  "--n-max", "20", "--reps", "2000", "--rho", "-1")  # fmt: skip
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["score"] == "rings" and doc["p1"] is None and doc["exact_reject_rate"] <= ALPHA
    alt = _stopping("--score", "rings", "--ring-probs", "0.5,0.2,0.2,0.1",
                    "--ring-probs-compare", "0.1,0.2,0.2,0.5", "--n-max", "20", "--reps", "2000")  # fmt: skip
    assert json.loads(alt.stdout)["exact_reject_rate"] > 0.5


@pytest.mark.parametrize(
    "args, where",
    [
        (("--p1", "0.3", "--p2", "0.3", "--rho", "-0.5"), "--rho"),  # feasible down to -0.43
        (("--p1", "0.3", "--p2", "0.3", "--rho", "2"), "--rho"),
        (("--score", "rings", "--ring-probs", "0.5,0.4"), "--ring-probs"),  # sums to 0.9
        (("--score", "rings"), "--ring-probs"),
        (("--score", "rings", "--ring-probs", "0.5,0.5", "--p1", "0.3"), "--p1"),
        (("--p1", "0.3", "--p2", "0.3", "--ring-probs", "0.5,0.5"), "--ring-probs"),
        (("--score", "rings", "--ring-probs", "0.5,0.5", "--rule", "group-sequential"), "--rule"),
        (("--score", "rings", "--ring-probs", "0.5,0.5", "--ring-probs-compare", "1,0,0"),
         "--ring-probs-compare"),
    ],
)  # fmt: skip
def test_stats_stopping_bad_input_is_one_line(args, where):
    r = cli("stats", "stopping", "--n-max", "10", *args)
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 1 and len(lines) == 1, r.stderr
    assert lines[0].startswith(f"evo0-eval: error: {where}: ") and "Traceback" not in r.stderr


def test_ring_and_staged_pairs_carry_the_sign_the_rule_is_valid_for():
    """A ring cell's pair sign is the sign of the ring difference (a tie is 0); a staged cell's
    is its overall success's (stages do not count): the signs the exact sizes above are of."""
    from types import SimpleNamespace

    from evo0_eval.stats.units import comparison_pairs

    ring, staged = ("ring", None, None), ("staged", None, None)
    unit = Unit("u", (ring, staged), Stopping(rule="anytime"), 4, ALPHA, frozenset({ring}))

    def row(cell, pair, policy, order, score=None, success=None):
        return SimpleNamespace(
            cell=cell, pair=pair, policy=policy, order=order, score=score, success=success
        )

    rows = [
        row(ring, 1, "pi0", 1, score=3), row(ring, 1, "evo0", 2, score=5),
        row(ring, 2, "pi0", 3, score=4), row(ring, 2, "evo0", 4, score=4),
        row(ring, 3, "pi0", 5, score=2), row(ring, 3, "evo0", 6, score=0),
        row(staged, 1, "pi0", 7, success=True), row(staged, 1, "evo0", 8, success=True),
        row(staged, 2, "pi0", 9, success=False), row(staged, 2, "evo0", 10, success=True),
    ]  # fmt: skip
    assert [p[1] for p in comparison_pairs(rows, unit, "pi0", "evo0")] == [1, 0, -1, 0, 1]
