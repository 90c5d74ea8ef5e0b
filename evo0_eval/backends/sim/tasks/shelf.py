"""Place tasks: a can onto a shelf spot (position and height vary per trial), the same with a
transparent bottle, and the frontal-view can task used by the robustness study.

Transparency is alpha blending only: MuJoCo's rasteriser draws no refraction, no caustics
and no view-dependent highlights through the glass, and the depth buffer still sees the
bottle as opaque, so a sim "transparent" bottle is easier than a real one.
"""

from __future__ import annotations

import mujoco
import numpy as np

from evo0_eval.backends.sim.scene import add_free_body, add_visual_disc
from evo0_eval.backends.sim.tasks.base import SceneTask, uniform_m
from evo0_eval.backends.sim.tasks.tabletop import add_bottle

CAN_R, CAN_HH = 0.033, 0.06
GLASS_R, GLASS_HH = 0.03, 0.08
SHELF_HALF, COASTER_HALF, COASTER_TOP = 0.07, 0.05, 0.006
SPOT_RGBA = (0.95, 0.85, 0.2, 1)


def add_platform(spec, half_xy: float, rgba, spot_radius: float) -> None:
    """Static body `target` whose origin is the top surface; its box is resized per trial."""
    body = spec.worldbody.add_body(name="target", pos=[0.1, 0, 0.05])
    body.add_geom(name="platform", type=mujoco.mjtGeom.mjGEOM_BOX,
                  size=[half_xy, half_xy, 0.025], pos=[0, 0, -0.025], rgba=list(rgba))
    add_visual_disc(body, "spot", spot_radius, 0.0006, SPOT_RGBA)


class CanShelf(SceneTask):
    objects = ("can",)
    pick = "can"
    _half_height = {"can": CAN_HH}

    def build(self, spec) -> None:
        add_free_body(spec, "can", "cylinder", (CAN_R, CAN_HH), [0.8, 0.1, 0.1, 1], 0.25)
        add_platform(spec, SHELF_HALF, (0.6, 0.45, 0.3, 1), self.params.spot_radius_mm / 1000)

    def sample(self, rng) -> dict:
        p = self.params
        return {self.pick: (uniform_m(rng, p.object_x_mm), uniform_m(rng, p.object_y_mm)),
                "target": (uniform_m(rng, p.shelf_x_mm), uniform_m(rng, p.shelf_y_mm),
                           uniform_m(rng, p.shelf_height_mm))}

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
        return ({"grasped": self.pick in memo["lifted"], "success": ok},
                {"distance_mm": round(dist * 1000, 2),
                 "target_height_mm": round(env.layout["target"][2] * 1000, 1)})


class Transparent(CanShelf):
    objects = ("bottle",)
    pick = "bottle"
    _half_height = {"bottle": GLASS_HH}

    def build(self, spec) -> None:
        add_bottle(spec, "bottle", [0.75, 0.9, 0.95, self.params.alpha], GLASS_R, GLASS_HH, 0.2)
        add_platform(spec, SHELF_HALF, (0.6, 0.45, 0.3, 1), self.params.spot_radius_mm / 1000)

    def grasp_z(self, env) -> float:
        return float(env.body_pos("bottle")[2] + 0.04)


class CanFrontal(CanShelf):
    """Can onto a coaster, seen from the front; staged under the distractor condition."""

    view = "frontal"
    objects = ("can", "distractor")
    _half_height = {"can": CAN_HH, "distractor": 0.075}

    def build(self, spec) -> None:
        add_free_body(spec, "can", "cylinder", (CAN_R, CAN_HH), [0.8, 0.1, 0.1, 1], 0.25)
        add_platform(spec, COASTER_HALF, (0.35, 0.35, 0.38, 1), self.params.spot_radius_mm / 1000)
        if "distractor" in self.flags:
            add_bottle(spec, "distractor", [0.2, 0.55, 0.85, 1])

    def sample(self, rng) -> dict:
        p = self.params
        return {"can": (uniform_m(rng, p.object_x_mm), uniform_m(rng, p.object_y_mm)),
                "target": (uniform_m(rng, p.target_x_mm), uniform_m(rng, p.target_y_mm),
                           COASTER_TOP)}

    def checks(self, env, memo) -> tuple[dict, dict]:
        picked = memo["first_lifted"] == "can"
        ok, dist = self.placed(env)
        placed = picked and ok
        return ({"grasped": "can" in memo["lifted"], "picked_correct": picked, "placed": placed,
                 "success": placed},
                {"distance_mm": round(dist * 1000, 2), "first_lifted": memo["first_lifted"]})


def distractor_xy(layout: dict, distance: float, side: int) -> tuple[float, float]:
    """Beside the can, across the can-to-target line, so it is near but not in the path."""
    can = np.asarray(layout["can"], float)
    path = np.asarray(layout["target"][:2], float) - can
    normal = np.array([-path[1], path[0]]) / max(np.linalg.norm(path), 1e-9)
    x, y = can + side * distance * normal
    return float(x), float(y)
