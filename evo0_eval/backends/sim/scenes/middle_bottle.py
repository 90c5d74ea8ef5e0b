"""The middle of three bottles. They stand in a row along the base camera's ray, so picking
the middle one without brushing a neighbour is a depth-perception problem (paper's Task 3).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from evo0_eval.backends.sim.config import Range, TaskSimBase
from evo0_eval.backends.sim.scenes._parts import BOTTLE_HH, add_bottle
from evo0_eval.backends.sim.scenes.base import SceneTask, register_scene, uniform_m


class MiddleBottleSim(TaskSimBase):
    scene: Literal["middle_bottle"] = "middle_bottle"
    object_x_mm: Range = (-30.0, 30.0)
    object_y_mm: Range = (-40.0, 40.0)
    spacing_mm: float = Field(95.0, ge=80, le=200, description="centre to centre, along the ray")
    lift_mm: float = Field(50.0, gt=0, le=200)
    moved_mm: float = Field(20.0, gt=0, le=100, description="neighbour displacement allowed")
    upright_deg: float = Field(15.0, gt=0, le=90)


@register_scene
class MiddleBottle(SceneTask):
    name = "middle_bottle"
    config_model = MiddleBottleSim
    params: MiddleBottleSim  # the validated sim block (SceneTask types it as the base)
    check_names = frozenset({"grasped", "success"})
    objects = ("bottle_near", "bottle_middle", "bottle_far")
    pick = "bottle_middle"
    _half_height = {n: BOTTLE_HH for n in objects}  # noqa: RUF012  read-only, per scene class

    def build(self, spec) -> None:
        for name, rgba in zip(
            self.objects, ([0.2, 0.6, 0.3, 1], [0.9, 0.6, 0.1, 1], [0.3, 0.4, 0.8, 1])
        ):
            add_bottle(spec, name, rgba)

    def sample(self, rng) -> dict:
        p = self.params
        x, y = uniform_m(rng, p.object_x_mm), uniform_m(rng, p.object_y_mm)
        s = p.spacing_mm / 1000  # the row runs along +y, away from the side camera
        return {"bottle_near": (x, y - s), "bottle_middle": (x, y), "bottle_far": (x, y + s)}

    def grasp_z(self, env) -> float:
        return float(env.body_pos("bottle_middle")[2] + 0.04)

    def privileged(self, env) -> dict:
        priv = super().privileged(env)
        priv["lift_m"] = self.params.lift_mm / 1000 + 0.01
        return priv

    def checks(self, env, memo) -> tuple[dict, dict]:
        p = self.params
        rise = float(env.body_pos("bottle_middle")[2] - memo["start"]["bottle_middle"][2])
        lifted = rise >= p.lift_mm / 1000
        moved = {
            n: float(np.linalg.norm(env.body_pos(n)[:2] - memo["start"][n][:2]))
            for n in ("bottle_near", "bottle_far")
        }
        calm = all(m <= p.moved_mm / 1000 for m in moved.values()) and all(
            self.upright(env, n, p.upright_deg) for n in moved
        )
        return (
            {"grasped": "bottle_middle" in memo["lifted"], "success": lifted and calm},
            {
                "lift_mm": round(rise * 1000, 2),
                "neighbours_ok": calm,
                **{f"{n}_moved_mm": round(v * 1000, 2) for n, v in moved.items()},
            },
        )
