import numpy as np
import pytest
from scipy.stats import binom

from evo0_eval.stats import power as pw
from evo0_eval.stats import region
from tests.stats.brute import two_sided_reject


@pytest.fixture(autouse=True)
def cache_home(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    region.clear_memory()
    yield
    region.clear_memory()


def test_issue_anchor_15_per_arm():
    """Issue 12: 15 per arm at 30 % detect (80 % power) only a rise to about 80 %, and
    30 % -> 70 % has power 0.59 under exact Boschloo enumeration."""
    assert pw.exact_power(0.3, 0.7, 15) == pytest.approx(0.59, abs=0.005)
    res = pw.mde(0.3, 15, 0.8)
    assert res.p2_up == pytest.approx(0.80, abs=0.01) and res.method == pw.EXACT_METHOD
    assert pw.trials_needed(0.3, 0.8, 0.8).n == 15


@pytest.mark.slow
@pytest.mark.parametrize("n", [5, 8, 11])
@pytest.mark.parametrize("p1,p2", [(0.3, 0.7), (0.1, 0.5), (0.5, 0.55), (0.0, 0.6), (0.9, 1.0)])
def test_exact_power_equals_brute_force(n, p1, p2):
    rej = two_sided_reject(n, 0.05)
    x = np.arange(n + 1)
    joint = binom.pmf(x, n, p1)[:, None] * binom.pmf(x, n, p2)[None, :]
    assert pw.exact_power(p1, p2, n) == pytest.approx(float(joint[rej].sum()), abs=1e-12)


@pytest.mark.slow
def test_exact_power_matches_simulation():
    """20,000 simulated pairs of arms, each decided by scipy's own two-sided test."""
    n, p1, p2 = 10, 0.2, 0.7
    rng = np.random.default_rng(12)
    x1, x2 = rng.binomial(n, p1, 20_000), rng.binomial(n, p2, 20_000)
    hits = two_sided_reject(n, 0.05)[x1, x2].mean()
    exact = pw.exact_power(p1, p2, n)
    se = np.sqrt(exact * (1 - exact) / 20_000)
    assert abs(hits - exact) < 4 * se


def test_power_is_zero_without_a_test():
    assert pw.exact_power(0.1, 0.9, 4) == 0.0  # the report gives no p-value below 5 per arm


@pytest.mark.slow
@pytest.mark.parametrize("n", [5, 10, 20, 30])
@pytest.mark.parametrize(
    "p1,p2", [(0.3, 0.7), (0.1, 0.4), (0.5, 0.65), (0.0, 0.3), (0.7, 1.0), (0.8, 0.2)]
)
def test_upper_bound_never_below_exact(n, p1, p2):
    assert pw.power_upper_bound(p1, p2, n) >= pw.exact_power(p1, p2, n)


@pytest.mark.parametrize(
    "p1,p2,n", [(0.3, 0.4, 100), (0.5, 0.6, 400), (0.1, 0.3, 80), (0.7, 0.5, 200)]
)
def test_normal_power_vs_statsmodels(p1, p2, n):
    from statsmodels.stats.proportion import power_proportions_2indep

    ref = power_proportions_2indep(
        p2 - p1, p1, n, ratio=1, alpha=0.05, alternative="two-sided", return_results=False
    )
    assert pw.normal_power(p1, p2, n) == pytest.approx(float(ref), abs=0.01)


@pytest.mark.slow
def test_trials_needed_reports_the_first_n_reaching_the_target():
    res = pw.trials_needed(0.2, 0.7, 0.8)
    assert res.method == pw.EXACT_METHOD and res.power_achieved >= 0.8
    assert res.power_achieved == pw.exact_power(0.2, 0.7, res.n)
    assert all(pw.exact_power(0.2, 0.7, n) < 0.8 for n in range(2, res.n))


def test_trials_needed_above_60_is_the_normal_approximation():
    res = pw.trials_needed(0.3, 0.4, 0.8)
    assert res.method == pw.NORMAL_METHOD and res.n > 60
    assert pw.normal_power(0.3, 0.4, res.n) >= 0.8 > pw.normal_power(0.3, 0.4, res.n - 1)
    assert res.n == pytest.approx(356, abs=5)  # textbook formula: 2 arms x ~356 for 30 -> 40 %
    assert pw.trials_needed(0.4, 0.3, 0.8).n == res.n  # symmetric


def test_mde_brackets_the_target_on_both_sides():
    res = pw.mde(0.5, 20, 0.8)
    assert res.p2_up is not None and res.p2_down is not None
    assert res.p2_up - 0.5 == pytest.approx(0.5 - res.p2_down, abs=1e-6)  # symmetric at 0.5
    assert pw.exact_power(0.5, res.p2_up, 20) >= 0.8 > pw.exact_power(0.5, res.p2_up - 1e-3, 20)
    assert pw.mde(0.3, 15).p2_down is None  # even 0 % is not detected with 80 % power
    assert pw.mde(0.3, 4).p2_up is None  # no test at all below 5 per arm


def test_mde_above_60_uses_the_approximation():
    res = pw.mde(0.3, 100, 0.8)
    assert res.method == pw.NORMAL_METHOD
    assert pw.normal_power(0.3, res.p2_up, 100) == pytest.approx(0.8, abs=1e-4)


def _mde_by_power_calls(p1: float, n: int, end: float) -> float | None:
    """The bisection as a reference: pw.power at every step (the old way, one region
    product per step), so the faster bisection must give exactly these values."""
    if p1 == end or pw.power(p1, end, n).power_achieved < 0.8:
        return None
    near, far = p1, end
    for _ in range(40):
        mid = (near + far) / 2
        if pw.power(p1, mid, n).power_achieved >= 0.8:
            far = mid
        else:
            near = mid
    return far


def test_mde_takes_p1s_half_of_the_product_once_per_bisection(monkeypatch):
    """Work counted, never timed: the report's minimum-detectable-effect bisections move
    p2 only, so the binomial pmf of p1 is computed once per bisection, not per step, and
    the values are exactly those of power() at every step."""
    n = 15
    want = (_mde_by_power_calls(0.3, n, 1.0), _mde_by_power_calls(0.3, n, 0.0))
    calls: list[float] = []
    real = binom.pmf
    monkeypatch.setattr(binom, "pmf", lambda x, n, p: calls.append(p) or real(x, n, p))
    res = pw.mde(0.3, n, 0.8)
    assert (res.p2_up, res.p2_down) == want
    assert calls.count(0.3) == 2  # one per bisection (up and down)
    # then one pmf of p2 per step: each end, and the 40 halvings of the one that crosses
    # (15 per arm at 30 % cannot detect a fall to 0 %: that bisection stops at its end)
    assert want[1] is None and len(calls) == 2 + 2 + 40
