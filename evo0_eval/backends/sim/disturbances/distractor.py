"""A distractor bottle beside the can, across the can-to-target line (near, not in the path)."""

from __future__ import annotations

from typing import Literal

from pydantic import Field

from evo0_eval.backends.sim.config import Range
from evo0_eval.backends.sim.disturbances.base import Disturbance, register_disturbance


@register_disturbance
class Distractor(Disturbance):
    disturbance: Literal["distractor"] = "distractor"
    offset_mm: Range = Field((75.0, 95.0), description="distance of the distractor from the object")

    flags = frozenset({"distractor"})
    needs = "distractor"

    def apply_layout(self, layout, rng, view) -> None:
        from evo0_eval.backends.sim.scenes._parts import distractor_xy

        distance = rng.uniform(*self.offset_mm) / 1000
        layout["distractor"] = distractor_xy(layout, distance, int(rng.choice([-1, 1])))
