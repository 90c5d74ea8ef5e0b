"""Scenes and disturbances own their names: each registers itself once, a second class under
a taken name is refused, a miss suggests the nearest name, and `validate` loads no MuJoCo."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Literal

import pytest

from evo0_eval.backends.sim.config import TaskSimBase
from evo0_eval.backends.sim.disturbances import DISTURBANCES, Disturbance
from evo0_eval.backends.sim.scenes import SCENES, SceneTask


def test_every_shipped_scene_and_disturbance_is_registered_from_its_own_file():
    assert SCENES.names() == [
        "can_frontal",
        "can_shelf",
        "centering",
        "middle_bottle",
        "peg_in_hole",
        "transparent",
    ]
    assert DISTURBANCES.names() == [
        "camera_tilt",
        "cloth",
        "distractor",
        "none",
        "target_raise",
        "target_shift",
    ]
    for name in SCENES.names():
        cls = SCENES.get(name)
        assert cls.__module__.endswith(f".scenes.{name}")
        assert cls.config_model().scene == name and cls.check_names
    for name in DISTURBANCES.names():
        assert DISTURBANCES.get(name).__module__.endswith(f".disturbances.{name}")


def test_a_taken_name_is_refused():
    class Impostor(SceneTask):
        name = "centering"
        config_model = SCENES.get("centering").config_model

    with pytest.raises(ValueError, match="scene 'centering' is already registered by .*Centering"):
        SCENES.register(Impostor)

    class Calm(Disturbance):
        disturbance: Literal["cloth"] = "cloth"

    with pytest.raises(ValueError, match="disturbance 'cloth' is already registered"):
        DISTURBANCES.register(Calm)


def test_a_scene_name_must_match_its_config_literal():
    class Odd(TaskSimBase):
        scene: Literal["odd"] = "odd"

    class Even(SceneTask):
        name = "even"
        config_model = Odd

    with pytest.raises(ValueError, match="scene literal must be 'even'"):
        SCENES.register(Even)
    assert "even" not in SCENES and "odd" not in SCENES


def test_a_miss_suggests_the_nearest_name():
    with pytest.raises(
        LookupError,
        match=r"unknown scene 'centring' \(did you mean 'centering'\?\); "
        r"known: can_frontal, ",
    ):
        SCENES.get("centring")
    with pytest.raises(LookupError, match=r"did you mean 'target_shift'"):
        DISTURBANCES.get("target_shfit")


def test_a_disturbance_is_its_own_parameters_and_applies_them():
    import numpy as np

    shift = DISTURBANCES.get("target_shift").model_validate({"disturbance": "target_shift"})
    assert shift.amount == ("back_mm", "mm") and shift.needs == "target"
    moved = shift.with_amount(20)
    layout = {"target": (0.1, 0.0, 0.0)}
    moved.apply_layout(layout, np.random.default_rng(0), "frontal")
    assert layout["target"][0] == pytest.approx(0.08)  # frontal camera at +x: away is -x


def test_validating_sim_blocks_loads_no_mujoco_and_sets_no_environment():
    code = (
        "import os, sys; from evo0_eval.protocol.loader import load_protocol; "
        "from evo0_eval.backends.sim.validate import validate_sim; "
        "assert validate_sim(load_protocol('protocols/sim/smoke.yaml')) == []; "
        "print('mujoco' in sys.modules, os.environ.get('MUJOCO_GL'))"
    )
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=env,
        cwd=Path(__file__).parents[3],
        check=True,
    )
    assert out.stdout.split() == ["False", "None"]
