"""Props shared by several scenes (bottles, platforms, where a distractor stands); not a
scene itself (the leading underscore keeps the registry from importing it as one)."""

from __future__ import annotations

import numpy as np

from evo0_eval.backends.sim.scene import add_free_body, add_visual_disc, load_mujoco

BOTTLE_R, BOTTLE_HH = 0.03, 0.075
CAN_R, CAN_HH = 0.033, 0.06
SHELF_HALF, COASTER_HALF, COASTER_TOP = 0.07, 0.05, 0.006
SPOT_RGBA = (0.95, 0.85, 0.2, 1)


def add_bottle(spec, name: str, rgba, radius=BOTTLE_R, half_height=BOTTLE_HH, mass=0.3):
    """A bottle: a body cylinder with a neck; the body geom carries the object's name."""
    mujoco = load_mujoco()
    body = add_free_body(spec, name, "cylinder", (radius, half_height), rgba, mass)
    body.add_geom(
        name=f"{name}_neck",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[radius * 0.4, 0.02, 0],
        pos=[0, 0, half_height + 0.02],
        rgba=rgba,
        mass=mass * 0.05,
    )
    return body


def add_platform(spec, half_xy: float, rgba, spot_radius: float) -> None:
    """Static body `target` whose origin is the top surface; its box is resized per trial."""
    mujoco = load_mujoco()
    body = spec.worldbody.add_body(name="target", pos=[0.1, 0, 0.05])
    body.add_geom(
        name="platform",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[half_xy, half_xy, 0.025],
        pos=[0, 0, -0.025],
        rgba=list(rgba),
    )
    add_visual_disc(body, "spot", spot_radius, 0.0006, SPOT_RGBA)


def distractor_xy(layout: dict, distance: float, side: int) -> tuple[float, float]:
    """Beside the can, across the can-to-target line, so it is near but not in the path."""
    can = np.asarray(layout["can"], float)
    path = np.asarray(layout["target"][:2], float) - can
    normal = np.array([-path[1], path[0]]) / max(np.linalg.norm(path), 1e-9)
    x, y = can + side * distance * normal
    return float(x), float(y)
