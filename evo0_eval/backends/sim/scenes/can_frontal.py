"""The frontal-view can task of the robustness study: a can onto a coaster, staged
(`picked_correct`: the first object lifted was the can, `placed`) under the distractor."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from evo0_eval.backends.sim.config import Range, TaskSimBase
from evo0_eval.backends.sim.scene import add_free_body
from evo0_eval.backends.sim.scenes._parts import (
    CAN_HH,
    CAN_R,
    COASTER_HALF,
    COASTER_TOP,
    add_bottle,
    add_platform,
)
from evo0_eval.backends.sim.scenes.base import register_scene, uniform_m
from evo0_eval.backends.sim.scenes.can_shelf import CanShelf


class FrontalSim(TaskSimBase):
    scene: Literal["can_frontal"] = "can_frontal"
    object_x_mm: Range = (-40.0, 20.0)
    object_y_mm: Range = (-130.0, -70.0)
    target_x_mm: Range = (-30.0, 30.0)
    target_y_mm: Range = (60.0, 120.0)
    spot_radius_mm: float = Field(20.0, gt=0, le=100)


@register_scene
class CanFrontal(CanShelf):
    """Can onto a coaster, seen from the front; staged under the distractor condition."""

    # Its own scene on CanShelf's code: its config and objects are not CanShelf's (the ignores)
    name = "can_frontal"
    config_model = FrontalSim  # type: ignore[assignment]  # not a ShelfSim
    params: FrontalSim  # type: ignore[assignment]  # (so neither are its params)
    check_names = frozenset({"grasped", "picked_correct", "placed", "success"})
    features = frozenset({"target", "platform", "distractor"})

    view = "frontal"
    objects = ("can", "distractor")  # type: ignore[assignment]  # two, not one
    _half_height = {"can": CAN_HH, "distractor": 0.075}  # noqa: RUF012  read-only, per scene class

    def build(self, spec) -> None:
        add_free_body(spec, "can", "cylinder", (CAN_R, CAN_HH), [0.8, 0.1, 0.1, 1], 0.25)
        add_platform(spec, COASTER_HALF, (0.35, 0.35, 0.38, 1), self.params.spot_radius_mm / 1000)
        if "distractor" in self.flags:
            add_bottle(spec, "distractor", [0.2, 0.55, 0.85, 1])

    def sample(self, rng) -> dict:
        p = self.params
        return {
            "can": (uniform_m(rng, p.object_x_mm), uniform_m(rng, p.object_y_mm)),
            "target": (uniform_m(rng, p.target_x_mm), uniform_m(rng, p.target_y_mm), COASTER_TOP),
        }

    def checks(self, env, memo) -> tuple[dict, dict]:
        picked = memo["first_lifted"] == "can"
        ok, dist = self.placed(env)
        placed = picked and ok
        return (
            {
                "grasped": "can" in memo["lifted"],
                "picked_correct": picked,
                "placed": placed,
                "success": placed,
            },
            {"distance_mm": round(dist * 1000, 2), "first_lifted": memo["first_lifted"]},
        )
