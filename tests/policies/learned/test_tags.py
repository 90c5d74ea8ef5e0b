"""Sim failure tags from the scene's own checks (issue 10 §4.4)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import import_or_need

import_or_need("mujoco", "the sim extra is not installed")

pytestmark = [pytest.mark.sim]


class _Env:
    def __init__(self, tilted: bool):
        self.quat = np.array([0.7071, 0.7071, 0, 0]) if tilted else np.array([1.0, 0, 0, 0])

    def body_quat(self, name):
        return self.quat


def _scene():
    from evo0_eval.backends.sim.scenes import SCENES

    cls = SCENES.get("can_frontal")
    return cls(cls.config_model())


@pytest.mark.parametrize(
    "memo, tilted, success, expected",
    [
        ({"first_lifted": None, "lifted": set()}, False, False, ["not_grasped"]),
        (
            {"first_lifted": "distractor", "lifted": {"distractor"}},
            False,
            False,
            ["wrong_object", "not_grasped"],
        ),
        ({"first_lifted": "can", "lifted": {"can"}}, True, False, ["dropped"]),
        ({"first_lifted": "can", "lifted": {"can"}}, False, False, ["off_target"]),
        ({"first_lifted": "can", "lifted": {"can"}}, False, True, []),
    ],
)
def test_scene_failure_tags(memo, tilted, success, expected):
    assert _scene().failure_tags(_Env(tilted), memo, {"success": success}) == expected


def test_protocol_words_win_and_sim_tags_need_no_declaration():
    from evo0_eval.backends.sim.episode import to_outcome
    from evo0_eval.protocol.schema import Protocol

    protocol = Protocol.model_validate(
        {
            "name": "t",
            "version": "1",
            "policies": {"baseline": "a", "compare": ["b"]},
            "tasks": [
                {
                    "id": "t",
                    "title": "t",
                    "instruction": "i",
                    "trials": 1,
                    "score": {"kind": "binary"},
                }
            ],
        }
    )
    cell = protocol.cells()[0]
    checks = {"success": False, "grasped": False}
    out = to_outcome(cell, checks, {"timed_out": True}, ["no_grasp"], ["not_grasped"])
    assert out.tags == ("no_grasp", "timeout")  # the protocol's word; timeout always allowed
    out = to_outcome(cell, {"success": False, "grasped": True}, {}, [], ["off_target"])
    assert out.tags == ("off_target",)
