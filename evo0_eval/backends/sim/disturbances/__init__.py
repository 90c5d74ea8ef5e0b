"""Disturbances applied at reset, one per module; each registers itself with
`@register_disturbance`. `DISTURBANCES.get(name)` finds one by its `disturbance:` key."""

from evo0_eval.backends.sim.disturbances.base import DISTURBANCES, Disturbance, register_disturbance

__all__ = ["DISTURBANCES", "Disturbance", "register_disturbance"]
