"""The cylinder on a five-ring target (rings score: 5 = innermost ring)."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, model_validator

from evo0_eval.backends.sim.config import Range, TaskSimBase
from evo0_eval.backends.sim.scene import add_free_body, add_visual_disc
from evo0_eval.backends.sim.scenes.base import SceneTask, register_scene, uniform_m

CYL_R, CYL_HH = 0.02, 0.04
RING_COLOURS = ((0.9, 0.9, 0.9, 1), (0.2, 0.35, 0.8, 1))


class CenteringSim(TaskSimBase):
    scene: Literal["centering"] = "centering"
    target_x_mm: Range = (60.0, 130.0)
    target_y_mm: Range = (-60.0, 60.0)
    rings_mm: list[float] = Field([12.0, 24.0, 36.0, 48.0, 60.0], min_length=1)

    @model_validator(mode="after")
    def _rings_increase(self) -> CenteringSim:
        if any(b <= a for a, b in zip(self.rings_mm, self.rings_mm[1:])) or self.rings_mm[0] <= 0:
            raise ValueError("rings_mm must be positive and increasing (innermost first)")
        return self


@register_scene
class Centering(SceneTask):
    name = "centering"
    config_model = CenteringSim
    params: CenteringSim  # the validated sim block (SceneTask types it as the base)
    check_names = frozenset({"ring", "grasped"})
    features = frozenset({"target"})
    objects = ("cylinder",)
    pick = "cylinder"
    _half_height = {"cylinder": CYL_HH}  # noqa: RUF012  read-only, per scene class

    def build(self, spec) -> None:
        add_free_body(spec, "cylinder", "cylinder", (CYL_R, CYL_HH), [0.85, 0.2, 0.15, 1], 0.1)
        target = spec.worldbody.add_body(name="target", pos=[0.1, 0, 0])
        radii = [r / 1000 for r in self.params.rings_mm]
        for i, r in enumerate(reversed(radii)):  # outermost lowest, so inner rings show on top
            add_visual_disc(
                target, f"ring{len(radii) - i}", r, 0.0006 * (i + 1), RING_COLOURS[i % 2]
            )

    def sample(self, rng) -> dict:
        p = self.params
        return {
            "cylinder": (uniform_m(rng, p.object_x_mm), uniform_m(rng, p.object_y_mm)),
            "target": (uniform_m(rng, p.target_x_mm), uniform_m(rng, p.target_y_mm), 0.0),
        }

    def apply(self, env, layout) -> None:
        super().apply(env, layout)
        env.set_fixture("target", layout["target"])

    def grasp_z(self, env) -> float:
        return float(env.body_pos("cylinder")[2] + CYL_HH - 0.03)

    def place(self, env) -> dict:
        x, y, z = env.layout["target"]
        return {"pos": [x, y, z + CYL_HH]}

    def ring(self, dist_m: float) -> int:
        """5 for the innermost ring … 1 for the outermost, 0 outside all rings."""
        radii = [r / 1000 for r in self.params.rings_mm]
        inside = [i for i, r in enumerate(radii) if dist_m <= r]
        return len(radii) - inside[0] if inside else 0

    def checks(self, env, memo) -> tuple[dict, dict]:
        pos = env.body_pos("cylinder")
        dist = float(np.linalg.norm(pos[:2] - np.asarray(env.layout["target"][:2])))
        grasped = "cylinder" in memo["lifted"]
        upright = self.upright(env, "cylinder")
        ring = self.ring(dist) if grasped and upright else 0
        n = len(self.params.rings_mm)
        return (
            {"ring": ring, "grasped": grasped, "success": ring == n},
            {"distance_mm": round(dist * 1000, 2), "upright": upright},
        )
