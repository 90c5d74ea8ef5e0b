"""The target platform raised."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from evo0_eval.backends.sim.disturbances.base import Disturbance, register_disturbance


@register_disturbance
class TargetRaise(Disturbance):
    disturbance: Literal["target_raise"] = "target_raise"
    up_mm: float | None = Field(None, ge=0, le=100)

    needs = "platform"
    amount = ("up_mm", "mm")

    def apply_layout(self, layout, rng, view) -> None:
        x, y, z = layout["target"]
        layout["target"] = (x, y, z + self.up_mm / 1000)  # type: ignore[operator]  # set by then
