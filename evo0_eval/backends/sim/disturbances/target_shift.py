"""The target moved away from the base camera, along the table."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from evo0_eval.backends.sim.disturbances.base import Disturbance, register_disturbance
from evo0_eval.backends.sim.scene import BASE_VIEWS


@register_disturbance
class TargetShift(Disturbance):
    disturbance: Literal["target_shift"] = "target_shift"
    back_mm: float | None = Field(None, ge=-100, le=100, description="away from the base camera")

    needs = "target"
    amount = ("back_mm", "mm")

    def apply_layout(self, layout, rng, view) -> None:
        back_m = self.back_mm / 1000  # type: ignore[operator]  # set (validate: written or the level's)
        eye, at = (np.asarray(v, float) for v in BASE_VIEWS[view])
        away = (at - eye)[:2] / np.linalg.norm((at - eye)[:2])
        x, y, z = layout["target"]
        layout["target"] = (x + back_m * away[0], y + back_m * away[1], z)
