"""The shelf task with a see-through bottle.

Transparency is alpha blending only: MuJoCo's rasteriser draws no refraction, no caustics
and no view-dependent highlights through the glass, and the depth buffer still sees the
bottle as opaque, so a sim "transparent" bottle is easier than a real one.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from evo0_eval.backends.sim.scenes._parts import SHELF_HALF, add_bottle, add_platform
from evo0_eval.backends.sim.scenes.base import register_scene
from evo0_eval.backends.sim.scenes.can_shelf import CanShelf, ShelfSim

GLASS_R, GLASS_HH = 0.03, 0.08


class TransparentSim(ShelfSim):
    scene: Literal["transparent"] = "transparent"  # type: ignore[assignment]  # its own scene name
    alpha: float = Field(0.25, gt=0, lt=1)


@register_scene
class Transparent(CanShelf):
    name = "transparent"
    config_model = TransparentSim
    params: TransparentSim  # the validated sim block (SceneTask types it as the base)
    check_names = frozenset({"grasped", "success"})
    objects = ("bottle",)
    pick = "bottle"
    _half_height = {"bottle": GLASS_HH}  # noqa: RUF012  read-only, per scene class

    def build(self, spec) -> None:
        add_bottle(spec, "bottle", [0.75, 0.9, 0.95, self.params.alpha], GLASS_R, GLASS_HH, 0.2)
        add_platform(spec, SHELF_HALF, (0.6, 0.45, 0.3, 1), self.params.spot_radius_mm / 1000)

    def grasp_z(self, env) -> float:
        return float(env.body_pos("bottle")[2] + 0.04)
