"""Scores are what the scene says: objects put at known poses get the expected score."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from evo0_eval.backends.sim import seeding
from evo0_eval.backends.sim.config import ProtocolSim
from evo0_eval.backends.sim.env import SimEnv
from evo0_eval.backends.sim.scenes.can_frontal import FrontalSim
from evo0_eval.backends.sim.scenes.can_shelf import ShelfSim
from evo0_eval.backends.sim.scenes.centering import CenteringSim
from evo0_eval.backends.sim.scenes.middle_bottle import MiddleBottleSim
from evo0_eval.backends.sim.scenes.peg_in_hole import PegSim

pytestmark = pytest.mark.sim


def fresh(params, flags=frozenset(), index=0):
    env = SimEnv(params, ProtocolSim(), flags)
    layout = env.task.sample(seeding.initial_rng(3, params.scene, index))
    env.reset(layout, [], "do it")
    return env


def settle(env, name, xyz, quat=(1, 0, 0, 0)):
    env.set_free(name, xyz, quat)
    mujoco.mj_forward(env.model, env.data)


def lifted(env, *names):
    memo = env.task.start_tracking(env)
    memo["lifted"] = set(names)
    memo["first_lifted"] = names[0] if names else None
    return memo


@pytest.mark.parametrize(
    "radius_mm,ring", [(0, 5), (8, 5), (18, 4), (30, 3), (42, 2), (54, 1), (70, 0)]
)
def test_cylinder_at_known_radius_gets_its_ring(radius_mm, ring):
    env = fresh(CenteringSim())
    memo = lifted(env, "cylinder")
    tx, ty, _ = env.layout["target"]
    settle(env, "cylinder", (tx + radius_mm / 1000, ty, 0.04))
    checks, metrics = env.task.checks(env, memo)
    assert checks["ring"] == ring
    assert metrics["distance_mm"] == pytest.approx(radius_mm, abs=0.01)


def test_cylinder_knocked_over_or_never_grasped_scores_zero():
    env = fresh(CenteringSim())
    tx, ty, _ = env.layout["target"]
    settle(env, "cylinder", (tx, ty, 0.04))
    assert env.task.checks(env, lifted(env))[0]["ring"] == 0  # in the bullseye, never grasped
    lying = (np.cos(np.pi / 4), np.sin(np.pi / 4), 0, 0)
    settle(env, "cylinder", (tx, ty, 0.02), lying)
    assert env.task.checks(env, lifted(env, "cylinder"))[0]["ring"] == 0


def test_peg_scores_by_depth_and_hole():
    env = fresh(PegSim())
    task = env.task
    x, y = task.hole_xy(env.layout)
    settle(env, "peg", (x, y, 0.05))  # fully down: 40 mm deep in the instructed hole
    assert task.checks(env, lifted(env, "peg"))[0]["success"]
    settle(env, "peg", (x, y, 0.05 + 0.025))  # only 15 mm in; 20 needed
    checks, metrics = task.checks(env, lifted(env, "peg"))
    assert not checks["success"] and metrics["depth_mm"] == pytest.approx(15, abs=0.01)
    other = dict(env.layout, hole=(env.layout["hole"] + 1) % 3)
    ox, oy = task.hole_xy(other)
    settle(env, "peg", (ox, oy, 0.05))  # deep, but in the wrong hole
    assert not task.checks(env, lifted(env, "peg"))[0]["success"]


def test_middle_bottle_needs_lift_and_calm_neighbours():
    env = fresh(MiddleBottleSim())
    memo = lifted(env, "bottle_middle")
    start = memo["start"]["bottle_middle"]
    settle(env, "bottle_middle", (start[0], start[1], start[2] + 0.06))
    assert env.task.checks(env, memo)[0]["success"]
    near = memo["start"]["bottle_near"]
    settle(env, "bottle_near", (near[0] + 0.03, near[1], near[2]))
    checks, metrics = env.task.checks(env, memo)
    assert not checks["success"] and metrics["bottle_near_moved_mm"] == pytest.approx(30, abs=0.01)


def test_can_on_shelf_spot_only_counts_on_the_shelf():
    env = fresh(ShelfSim())
    x, y, top = env.layout["target"]
    settle(env, "can", (x + 0.01, y, top + 0.06))
    assert env.task.checks(env, lifted(env, "can"))[0]["success"]
    settle(env, "can", (x + 0.05, y, top + 0.06))  # outside the 30 mm spot
    assert not env.task.checks(env, lifted(env, "can"))[0]["success"]
    settle(env, "can", (x, y, 0.06))  # under the spot, on the table
    assert not env.task.checks(env, lifted(env, "can"))[0]["success"]


def test_frontal_stages_follow_which_object_was_lifted_first():
    env = fresh(FrontalSim(), frozenset({"distractor"}))
    env.layout["distractor"] = (0.1, -0.2)
    env.task.apply(env, env.layout)
    x, y, top = env.layout["target"]
    settle(env, "can", (x, y, top + 0.06))
    good = env.task.checks(env, lifted(env, "can", "distractor"))[0]
    assert good["picked_correct"] and good["placed"]
    wrong = env.task.checks(env, lifted(env, "distractor", "can"))[0]
    assert not wrong["picked_correct"] and not wrong["placed"]
