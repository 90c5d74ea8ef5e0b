"""`sim:` blocks are checked with locations: unknown scene or parameter, bad ranges, no block."""

from __future__ import annotations

import re

import pytest

from evo0_eval.backends.sim.validate import resolve_sim, validate_sim
from evo0_eval.errors import ProtocolErrors
from evo0_eval.protocol.loader import load_protocol
from tests.backends.sim.conftest import write_protocol
from tests.conftest import PROTOCOLS

LOC = r"^.+\.yaml:\d+:\d+: "


def errors_for(tmp_path, text: str) -> list[str]:
    write_protocol(tmp_path, ("centering", "can_frontal"), name="base.yaml")
    path = tmp_path / "top.yaml"
    path.write_text(f"include: base.yaml\nname: top\n{text}")
    return validate_sim(load_protocol(path))


@pytest.mark.parametrize("name", ["realworld.yaml", "robustness.yaml", "smoke.yaml"])
def test_shipped_sim_protocols_are_clean(name):
    loaded = load_protocol(PROTOCOLS / "sim" / name)
    assert validate_sim(loaded) == []
    resolved = resolve_sim(loaded.protocol)
    assert set(resolved.tasks) == {t.id for t in loaded.protocol.tasks}


def test_unknown_scene_is_located_with_a_hint(tmp_path):
    errs = errors_for(tmp_path, "tasks:\n  - id: centering\n    sim: {scene: centring}\n")
    assert len(errs) == 1
    assert re.match(LOC, errs[0]) and "top.yaml:5:" in errs[0]
    assert "unknown scene 'centring' (did you mean 'centering'?)" in errs[0]


def test_unknown_parameter_and_bad_range(tmp_path):
    errs = errors_for(
        tmp_path,
        "tasks:\n  - id: centering\n    sim: {rings_m: [1, 2]}\n"
        "  - id: can_frontal\n    sim: {target_x_mm: [30, -30]}\n",
    )
    assert any("unknown parameter 'rings_m' (did you mean 'rings_mm'?)" in e for e in errs), errs
    assert any("target_x_mm: range [30.0, -30.0] has low > high" in e for e in errs), errs
    assert all(re.match(LOC, e) for e in errs)


def test_task_without_sim_block(tmp_path):
    path = tmp_path / "p.yaml"
    path.write_text(
        "name: p\nversion: '1'\npolicies: {baseline: a, compare: [b]}\n"
        "tasks:\n  - {id: t, title: T, instruction: go, trials: 1}\n"
    )
    errs = validate_sim(load_protocol(path))
    assert errs == [
        f"{path}:5:5: task 't' has no sim block (add sim: {{scene: ...}}; scenes: "
        "can_frontal, can_shelf, centering, middle_bottle, peg_in_hole, transparent)"
    ]


def test_ring_count_must_match_the_score(tmp_path):
    errs = errors_for(tmp_path, "tasks:\n  - id: centering\n    sim: {rings_mm: [10, 20, 30]}\n")
    assert any("rings_mm has 3 rings but the score max is 5" in e for e in errs), errs


def test_disturbances_need_a_kind_and_an_amount(tmp_path):
    errs = errors_for(
        tmp_path,
        """\
conditions:
  - {id: base, title: Base, sim: {disturbance: none}}
  - id: shift
    title: Shift
    tasks: [can_frontal]
    sim: {disturbance: target_shift}
    levels: [{id: far, title: Far, magnitude: 2, unit: cm}]
  - {id: odd, title: Odd, tasks: [can_frontal], sim: {disturbance: wobble}}
  - {id: none, title: Nothing, tasks: [can_frontal]}
""",
    )
    assert any("target_shift needs back_mm or a level magnitude in mm" in e for e in errs), errs
    assert any("unknown disturbance 'wobble'" in e for e in errs), errs
    assert any("condition 'none' level 'none' has no sim disturbance" in e for e in errs), errs


def test_policy_bindings_are_checked(tmp_path):
    errs = errors_for(
        tmp_path, "sim:\n  policies: {pio: 'scripted:oracle', evo0: 'scripte:oracle'}\n"
    )
    assert any("unknown policy 'pio' (did you mean 'pi0'?)" in e for e in errs), errs
    assert any("unknown policy scheme 'scripte' (did you mean 'scripted'?)" in e for e in errs), (
        errs
    )


def test_runtime_resolution_raises_every_error(tmp_path):
    path = write_protocol(tmp_path, ("centering",))
    protocol = load_protocol(path).protocol
    broken = protocol.model_copy(
        update={"tasks": [protocol.tasks[0].model_copy(update={"sim": {"scene": "nowhere"}})]}
    )
    with pytest.raises(ProtocolErrors, match=r"tasks\[0\]\.sim\.scene: unknown scene"):
        resolve_sim(broken)
