"""No disturbance: the base condition."""

from __future__ import annotations

from typing import Literal

from evo0_eval.backends.sim.disturbances.base import Disturbance, register_disturbance


@register_disturbance
class NoDisturbance(Disturbance):
    disturbance: Literal["none"] = "none"
