"""Deterministic curtailment (`stats.curtail`) against an independent enumeration: for every
outcome sequence of small n, the curtailed verdict is the full fixed sign test's, and the rule
stops at the first pair after which no completion can change that verdict (not later)."""

from __future__ import annotations

import itertools
import math
from functools import cache

import pytest

from evo0_eval.stats import curtail as ct


def _brute_p(w: int, l: int) -> float:
    d = w + l
    if d == 0:
        return 1.0
    k = max(w, l)
    return min(1.0, 2 * sum(math.comb(d, i) for i in range(k, d + 1)) / 2**d)


def _verdict(w: int, l: int, alpha: float) -> int:
    if w == l or _brute_p(w, l) > alpha:
        return 0
    return 1 if w > l else -1


def _reachable(w: int, l: int, r: int, alpha: float) -> frozenset[int]:
    """Every fixed verdict some completion of r remaining pairs reaches (all 3^r of them)."""

    @cache
    def go(w: int, l: int, r: int) -> frozenset[int]:
        if r == 0:
            return frozenset({_verdict(w, l, alpha)})
        return go(w + 1, l, r - 1) | go(w, l + 1, r - 1) | go(w, l, r - 1)

    return go(w, l, r)


@pytest.mark.parametrize("alpha", [0.05, 0.2, 0.5 - 1e-9])
@pytest.mark.parametrize("n_max", range(1, 9))
def test_the_curtailed_verdict_is_the_fixed_one_for_every_sequence(n_max, alpha):
    for seq in itertools.product((1, -1, 0), repeat=n_max):
        full = _verdict(seq.count(1), seq.count(-1), alpha)
        got = ct.run_curtail(list(seq), n_max, alpha)
        assert got.state != "continue"
        assert got.direction == full, seq
        assert (got.state == "decided") == (full != 0) or got.state == "n_max"
        # it stops exactly when the verdict first becomes settled
        first = next(
            k
            for k in range(n_max + 1)
            if len(_reachable(seq[:k].count(1), seq[:k].count(-1), n_max - k, alpha)) == 1
        )
        assert got.pairs == max(first, 1), (seq, got, first)


def test_without_futility_only_a_rejection_stops_early():
    got = ct.run_curtail([0] * 10, 10, 0.05, futility=False)
    assert got.state == "n_max" and got.pairs == 10
    assert ct.run_curtail([0] * 10, 10, 0.05).state == "futile"
    assert ct.run_curtail([1] * 16, 16, 0.05).pairs == 13  # 2 P(Bin(16, 1/2) >= 13) = 0.021


@pytest.mark.parametrize("pw,pl", [(0.3, 0.1), (0.2, 0.2), (0.5, 0.0), (0.1, 0.6)])
@pytest.mark.parametrize("futility", [True, False])
def test_exact_figures_match_an_enumeration_of_sequences(pw, pl, futility):
    n_max, alpha = 7, 0.1
    reject = pairs = 0.0
    for seq in itertools.product((1, -1, 0), repeat=n_max):
        prob = math.prod(pw if s > 0 else pl if s < 0 else 1 - pw - pl for s in seq)
        got = ct.run_curtail(list(seq), n_max, alpha, futility)
        reject += prob * (got.direction != 0)
        pairs += prob * got.pairs
        assert got.direction == _verdict(seq.count(1), seq.count(-1), alpha)
    r, e = ct.curtail_exact(pw, pl, n_max, alpha, futility)
    assert r == pytest.approx(reject, abs=1e-12) and e == pytest.approx(pairs, abs=1e-12)
    # the reject rate is the fixed design's: curtailment costs no power
    fixed = sum(
        math.comb(n_max, a)
        * math.comb(n_max - a, b)
        * pw**a
        * pl**b
        * (1 - pw - pl) ** (n_max - a - b)
        for a in range(n_max + 1)
        for b in range(n_max + 1 - a)
        if _verdict(a, b, alpha)
    )
    assert r == pytest.approx(fixed, abs=1e-12)


def test_stats_stopping_simulates_curtail_and_its_exact_figures_agree(tmp_path):
    import json

    from tests.conftest import cli

    args = ("stats", "stopping", "--p1", "0.2", "--p2", "0.7", "--n-max", "12")
    r = cli(*args, "--rule", "curtail", "--reps", "20000", "--format", "json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    pw, pl = 0.7 * 0.8, 0.2 * 0.3
    assert (d["exact_reject_rate"], d["exact_mean_pairs"]) == pytest.approx(
        ct.curtail_exact(pw, pl, 12, 0.05), abs=1e-12
    )
    # the vectorised simulation agrees with the exact figures (4 binomial standard errors)
    se = math.sqrt(d["exact_reject_rate"] * (1 - d["exact_reject_rate"]) / 20000)
    assert abs(d["reject_rate"] - d["exact_reject_rate"]) < 4 * se
    assert abs(d["mean_pairs"] - d["exact_mean_pairs"]) < 0.1
    rings = cli(
        "stats",
        "stopping",
        "--score",
        "rings",
        "--ring-probs",
        "0.5,0.5",
        "--n-max",
        "10",
        "--rule",
        "curtail",
    )
    assert rings.returncode == 1 and "curtail is for binary cells" in rings.stderr
