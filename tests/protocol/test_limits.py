"""Caps that `validate` enforces (issue 26 §7): total trials, cells, n_max and looks are
bounded before anything is expanded, and the stopping computations degrade to documented
approximations beyond their exact range instead of allocating."""

import itertools

import pytest

from evo0_eval.errors import ProtocolErrors, UserError
from evo0_eval.protocol import load_protocol
from evo0_eval.protocol.limits import CEILING, Limits, current
from evo0_eval.stats import sequential as sq
from evo0_eval.stats import sequential_sim as sim
from tests.conftest import cli, write

HEAD = """\
name: big
version: 1
policies: {baseline: a, compare: [b]}
"""


def grid(tasks: int, conditions: int, levels: int, trials: int = 10_000) -> str:
    lines = [HEAD, "tasks:\n"]
    lines += [
        f"  - {{id: t{i}, title: T, instruction: i, trials: {trials}}}\n" for i in range(tasks)
    ]
    lines.append("conditions:\n")
    for c in range(conditions):
        lines.append(f"  - id: c{c}\n    title: C\n    levels:\n")
        lines += [f"      - {{id: l{j}, title: L}}\n" for j in range(levels)]
    return "".join(lines)


def refused(path) -> list[str]:
    with pytest.raises(ProtocolErrors) as exc:
        load_protocol(path)
    return exc.value.lines


def test_a_400m_trial_grid_is_refused_in_located_lines(tmp_path, monkeypatch):
    path = write(tmp_path / "big.yaml", grid(50, 20, 20))
    built = []
    monkeypatch.setattr(
        "evo0_eval.protocol.schema.Protocol._build_cells", lambda self: built.append(1) or []
    )
    lines = refused(path)
    assert not built  # refused before the model built a single cell
    assert any(
        f"{path}:" in ln and "20,000 cells" in ln and "EVO0_EVAL_MAX_CELLS" in ln for ln in lines
    )
    assert any("400,000,000 trials to plan" in ln and "limit of 100,000" in ln for ln in lines)
    r = cli("validate", str(path))
    assert r.returncode == 1 and "Traceback" not in r.stderr and "cells" in r.stderr


def test_trials_cap_counts_policies_and_sweeps_and_is_configurable(tmp_path, monkeypatch):
    text = HEAD.replace("compare: [b]", "compare: [b, c]") + (
        "sweeps:\n  - {policy: c, parameter: k, values: [1, 2, 3]}\n"
        "tasks:\n  - {id: t, title: T, instruction: i, trials: 10}\n"
    )
    path = write(tmp_path / "s.yaml", text)
    assert len(load_protocol(path).protocol.policies.all) == 5  # 50 trials
    monkeypatch.setenv("EVO0_EVAL_MAX_TRIALS", "49")
    (line,) = refused(path)
    assert "50 trials to plan" in line and "limit of 49" in line
    assert load_protocol(path, planned=False).protocol  # an import plans nothing
    monkeypatch.setenv("EVO0_EVAL_MAX_TRIALS", "9999999")
    with pytest.raises(UserError) as exc:
        current()
    assert exc.value.location == "EVO0_EVAL_MAX_TRIALS" and "200,000" in str(exc.value)
    monkeypatch.delenv("EVO0_EVAL_MAX_TRIALS")
    assert current() == Limits() and CEILING.trials == 200_000


def test_looks_and_primary_n_max_are_capped_with_their_location(tmp_path):
    looks = ", ".join(str((i + 1) / 500) for i in range(500))
    path = write(
        tmp_path / "g.yaml",
        HEAD
        + (
            f"stopping: {{rule: group-sequential, n_max: 100, looks: [{looks}]}}\n"
            "tasks:\n  - {id: t, title: T, instruction: i, trials: 100}\n"
        ),
    )
    (line,) = refused(path)
    assert line.startswith(f"{path}:4:") and "500 looks" in line and "limit of 20" in line
    tasks = "".join(
        f"  - {{id: t{i}, title: T, instruction: i, trials: 1000}}\n" for i in range(11)
    )
    path = write(
        tmp_path / "p.yaml", HEAD + "stopping: {rule: anytime, scope: primary}\ntasks:\n" + tasks
    )
    (line,) = refused(path)
    assert "stopping unit of 11,000 pairs" in line and "EVO0_EVAL_MAX_N_MAX" in line
    ok = write(
        tmp_path / "ok.yaml",
        HEAD + "stopping: {rule: anytime, scope: primary, n_max: 900}\ntasks:\n" + tasks,
    )
    assert load_protocol(ok).protocol  # 11 cells x 900 pairs = 9,900


def test_anytime_beyond_the_exact_range_is_ville_without_a_grid(monkeypatch):
    def no_grid(n):
        raise AssertionError(f"a ({n} + 1)² grid was built")

    monkeypatch.setattr(sq, "log_e_grid", no_grid)
    n = sq.ANYTIME_EXACT_MAX + 1
    assert sq.anytime_threshold(10_000, 0.05) == pytest.approx(20.0)
    assert sq.anytime_p_value(40.0, 10_000) == pytest.approx(0.025)
    assert "Ville" in sq.anytime_method(n) and "exactly" in sq.anytime_method(n - 1)
    look = sq.run_anytime([1] * 10_000, 10_000, 0.05)
    assert look.state == "decided" and look.statistic >= 20
    out = sim.expected_pairs(0.3, 0.6, 10_000, reps=200)
    assert out["power"] > 0.9 and out["mean_pairs"] < 10_000
    with pytest.raises(ValueError, match="exact only up to"):
        sim.anytime_exact(0.3, 0.6, n)


def test_simulation_holds_a_bounded_chunk_at_a_time(monkeypatch):
    seen = []
    real = sim._anytime

    def spy(base, comp, *args):
        seen.append(base.size)
        return real(base, comp, *args)

    monkeypatch.setattr(sim, "_anytime", spy)
    sim.simulate(0.3, 0.5, 5_000, reps=1_000)
    assert max(seen) <= sim.CHUNK_PAIRS and sum(seen) == 5_000 * 1_000


def test_many_looks_use_bonferroni_boundaries_without_the_joint_normal(monkeypatch):
    from scipy.stats import norm

    def no_mvn(*args):
        raise AssertionError("the joint normal was integrated")

    monkeypatch.setattr(sq, "_inside", no_mvn)
    fracs = tuple((i + 1) / 20 for i in range(20))
    bounds = sq.gs_boundaries(fracs, 0.05, "pocock")
    spent = [sq.spent(t, 0.05, "pocock") for t in fracs]
    steps = [spent[0]] + [b - a for a, b in itertools.pairwise(spent)]
    assert bounds == pytest.approx([norm.isf(s / 2) for s in steps])
    look = sq.run_group_sequential([(0, 1)] * 200, 200, 0.05, fracs, "pocock")
    assert look.state == "decided" and 0 < look.p_value <= 0.05
    assert (
        sim.simulate(
            0.4, 0.4, 200, rule=sq.GROUP_SEQUENTIAL, reps=4000, looks=fracs, spending="pocock"
        ).reject_rate
        <= 0.05 + 0.01
    )
