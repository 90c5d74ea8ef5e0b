"""Every disturbance really changes the scene (pose or pixels); initial conditions are paired
across policies within a cell, and across cells only under common random numbers (by default
each cell draws its own, so pooled strata are independent)."""

from __future__ import annotations

import numpy as np
import pytest

from evo0_eval.backends.sim.episode import SimWorker, TrialSpec
from evo0_eval.protocol.loader import load_protocol
from tests.backends.sim.conftest import needs_gl
from tests.conftest import PROTOCOLS

pytestmark = pytest.mark.sim


def _worker(common_random_numbers: bool) -> SimWorker:
    protocol = load_protocol(PROTOCOLS / "sim" / "robustness.yaml").protocol
    analysis = protocol.analysis.model_copy(update={"common_random_numbers": common_random_numbers})
    protocol = protocol.model_copy(update={"analysis": analysis})
    return SimWorker(protocol, 5, {"pi0": "scripted:oracle", "evo0": "scripted:oracle"})


@pytest.fixture(scope="module")
def worker():
    """Common random numbers: a disturbed cell differs from base by its disturbance only."""
    w = _worker(True)
    yield w
    w.close()


def test_cells_draw_independently_by_default_but_policies_stay_paired():
    w = _worker(False)
    try:
        base = scene(w, "base", "base", 3)
        np.testing.assert_allclose(scene(w, "base", "base", 3, policy="evo0")["can"], base["can"])
        moved = scene(w, "position", "back_20mm", 3)
        np.testing.assert_allclose(
            scene(w, "position", "back_20mm", 3, policy="evo0")["can"], moved["can"]
        )
        assert not np.allclose(moved["can"], base["can"])
    finally:
        w.close()


def scene(worker, condition, level, index=0, policy="pi0"):
    env, _ = worker.prepare(TrialSpec(0, 0, "X", "can_frontal", condition, level, index, policy))
    d, h = env.data, env.h
    return {
        "can": env.body_pos("can").copy(),
        "target": env.body_pos("target").copy(),
        "top": float(env.layout["target"][2]),
        "cam": d.cam_xmat[h.base_cam].copy(),
        "wrist": d.cam_xmat[h.wrist_cam].copy(),
        "rgba": env.model.geom_rgba[h.cloth_geom].copy(),
        "layout": dict(env.layout),
        "env": env,
    }


def test_initial_conditions_are_paired_across_policies_and_conditions(worker):
    base = scene(worker, "base", "base", 3)
    for cond, level in (("base", "base"), ("position", "back_20mm"), ("camera", "tilt_up_10deg")):
        other = scene(worker, cond, level, 3, policy="evo0")
        np.testing.assert_allclose(other["can"], base["can"])
    assert not np.allclose(scene(worker, "base", "base", 4)["can"], base["can"])


@pytest.mark.parametrize("level,mm", [("back_10mm", 10), ("back_20mm", 20), ("back_30mm", 30)])
def test_target_shift_moves_the_target_away_from_the_camera(worker, level, mm):
    base, moved = scene(worker, "base", "base"), scene(worker, "position", level)
    delta = moved["target"] - base["target"]
    assert delta[0] == pytest.approx(-mm / 1000, abs=1e-9)  # frontal camera sits at +x
    assert abs(delta[1]) < 1e-9 and abs(delta[2]) < 1e-9


@pytest.mark.parametrize("level,mm", [("up_5mm", 5), ("up_10mm", 10), ("up_15mm", 15)])
def test_target_raise_lifts_the_platform_top(worker, level, mm):
    base, raised = scene(worker, "base", "base"), scene(worker, "height", level)
    assert raised["top"] - base["top"] == pytest.approx(mm / 1000)
    env = raised["env"]
    platform = env.model.geom("platform")
    top = env.data.geom_xpos[platform.id][2] + platform.size[2]
    assert top == pytest.approx(raised["top"])


@pytest.mark.parametrize("level,deg", [("tilt_up_10deg", 10), ("tilt_down_10deg", -10)])
def test_camera_tilt_pitches_the_base_camera_only(worker, level, deg):
    base, tilted = scene(worker, "base", "base"), scene(worker, "camera", level)
    fwd0, fwd1 = -base["cam"].reshape(3, 3)[:, 2], -tilted["cam"].reshape(3, 3)[:, 2]
    angle = np.degrees(np.arcsin(fwd1[2]) - np.arcsin(fwd0[2]))
    assert angle == pytest.approx(deg, abs=0.01)
    np.testing.assert_allclose(tilted["wrist"], base["wrist"])


def test_cloth_changes_the_table_colour(worker):
    base, blue = scene(worker, "base", "base"), scene(worker, "background", "blue_cloth")
    assert blue["rgba"][2] > 0.5 > blue["rgba"][0] and not np.allclose(blue["rgba"], base["rgba"])


def test_distractor_adds_a_bottle_beside_the_can(worker):
    plain, dis = scene(worker, "base", "base"), scene(worker, "distractor", "distractor")
    assert "distractor" not in plain["layout"]
    gap = np.linalg.norm(dis["env"].body_pos("distractor")[:2] - dis["can"][:2])
    assert 0.075 <= gap <= 0.095


@needs_gl
def test_every_disturbance_changes_the_base_pixels(worker):
    def pixels(cond, level):
        env, _ = worker.prepare(TrialSpec(0, 0, "X", "can_frontal", cond, level, 0, "pi0"))
        return env.cameras.render(env.data, (96, 128))["base"].astype(int)

    base = pixels("base", "base")
    assert np.array_equal(base, pixels("base", "base"))  # rendering itself is repeatable
    for cond, level in (
        ("distractor", "distractor"),
        ("background", "blue_cloth"),
        ("position", "back_10mm"),
        ("height", "up_5mm"),
        ("camera", "tilt_up_10deg"),
        ("camera", "tilt_down_10deg"),
    ):
        assert np.abs(pixels(cond, level) - base).sum() > 0, (cond, level)
