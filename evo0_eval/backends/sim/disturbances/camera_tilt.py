"""The base camera pitched about its own x axis; positive looks up. The wrist camera is unchanged."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from evo0_eval.backends.sim.disturbances.base import Disturbance, register_disturbance
from evo0_eval.backends.sim.scene import load_mujoco


@register_disturbance
class CameraTilt(Disturbance):
    disturbance: Literal["camera_tilt"] = "camera_tilt"
    deg: float | None = Field(None, ge=-45, le=45, description="positive tilts the view up")

    amount = ("deg", "deg")

    def apply_model(self, env) -> None:
        mujoco = load_mujoco()
        half = np.radians(self.deg) / 2  # type: ignore[arg-type]  # set (written or the level's)
        rot = np.array([np.cos(half), np.sin(half), 0.0, 0.0])
        out = np.zeros(4)
        mujoco.mju_mulQuat(out, env.model.cam_quat[env.h.base_cam].copy(), rot)
        env.model.cam_quat[env.h.base_cam] = out
