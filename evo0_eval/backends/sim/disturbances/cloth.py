"""Another table-cloth colour (default blue)."""

from __future__ import annotations

from typing import Literal

from evo0_eval.backends.sim.disturbances.base import Disturbance, register_disturbance


@register_disturbance
class Cloth(Disturbance):
    disturbance: Literal["cloth"] = "cloth"
    rgba: tuple[float, float, float, float] = (0.12, 0.25, 0.65, 1.0)

    def apply_model(self, env) -> None:
        env.model.geom_rgba[env.h.cloth_geom] = self.rgba
