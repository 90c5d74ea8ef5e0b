"""A can onto a shelf spot; the shelf's position and height vary per trial."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from evo0_eval.backends.sim.config import Range, TaskSimBase
from evo0_eval.backends.sim.scene import add_free_body
from evo0_eval.backends.sim.scenes._parts import CAN_HH, CAN_R, SHELF_HALF, add_platform
from evo0_eval.backends.sim.scenes.base import SceneTask, register_scene, uniform_m


class ShelfSim(TaskSimBase):
    scene: Literal["can_shelf"] = "can_shelf"
    shelf_x_mm: Range = (70.0, 130.0)
    shelf_y_mm: Range = (-80.0, 80.0)
    shelf_height_mm: Range = (60.0, 160.0)
    spot_radius_mm: float = Field(30.0, gt=0, le=100)


@register_scene
class CanShelf(SceneTask):
    name = "can_shelf"
    config_model = ShelfSim
    params: ShelfSim  # the validated sim block (SceneTask types it as the base)
    check_names = frozenset({"grasped", "success"})
    features = frozenset({"target", "platform"})
    objects = ("can",)
    pick = "can"
    _half_height = {"can": CAN_HH}  # noqa: RUF012  read-only, per scene class

    def build(self, spec) -> None:
        add_free_body(spec, "can", "cylinder", (CAN_R, CAN_HH), [0.8, 0.1, 0.1, 1], 0.25)
        add_platform(spec, SHELF_HALF, (0.6, 0.45, 0.3, 1), self.params.spot_radius_mm / 1000)

    def sample(self, rng) -> dict:
        p = self.params
        return {
            self.pick: (uniform_m(rng, p.object_x_mm), uniform_m(rng, p.object_y_mm)),
            "target": (
                uniform_m(rng, p.shelf_x_mm),
                uniform_m(rng, p.shelf_y_mm),
                uniform_m(rng, p.shelf_height_mm),
            ),
        }

    def apply(self, env, layout) -> None:
        super().apply(env, layout)
        env.set_platform("target", "platform", layout["target"])

    def grasp_z(self, env) -> float:
        return float(env.body_pos(self.pick)[2] + 0.01)

    def place(self, env) -> dict:
        x, y, top = env.layout["target"]
        return {"pos": [x, y, top + self.rest_z(self.pick)]}

    def placed(self, env) -> tuple[bool, float]:
        x, y, top = env.layout["target"]
        return self.resting_on(env, self.pick, (x, y), top, self.params.spot_radius_mm / 1000)

    def checks(self, env, memo) -> tuple[dict, dict]:
        ok, dist = self.placed(env)
        return (
            {"grasped": self.pick in memo["lifted"], "success": ok},
            {
                "distance_mm": round(dist * 1000, 2),
                "target_height_mm": round(env.layout["target"][2] * 1000, 1),
            },
        )
