"""Disturbances as data (dm_control's variation idea): small objects built from a level's sim
block, sampled with the trial's explicit generator, applied at reset.

`apply_layout` edits the sampled layout (where things are), `apply_model` edits the compiled
model (what things look like, where the camera points); `flags` asks for extra bodies.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evo0_eval.backends.sim import config as C
from evo0_eval.backends.sim.scene import BASE_VIEWS


@dataclass(frozen=True)
class Variation:
    flags: frozenset[str] = frozenset()

    def apply_layout(self, layout: dict, rng: np.random.Generator, view: str) -> None:
        pass

    def apply_model(self, env) -> None:
        pass


@dataclass(frozen=True)
class DistractorBottle(Variation):
    offset_mm: tuple[float, float] = (75.0, 95.0)
    flags: frozenset[str] = frozenset({"distractor"})

    def apply_layout(self, layout, rng, view) -> None:
        from evo0_eval.backends.sim.tasks.shelf import distractor_xy

        distance = rng.uniform(*self.offset_mm) / 1000
        layout["distractor"] = distractor_xy(layout, distance, int(rng.choice([-1, 1])))


@dataclass(frozen=True)
class ClothColour(Variation):
    rgba: tuple[float, float, float, float] = (0.12, 0.25, 0.65, 1.0)

    def apply_model(self, env) -> None:
        env.model.geom_rgba[env.h.cloth_geom] = self.rgba


@dataclass(frozen=True)
class TargetShift(Variation):
    back_m: float = 0.0

    def apply_layout(self, layout, rng, view) -> None:
        """Move the target away from the base camera, along the table."""
        eye, at = (np.asarray(v, float) for v in BASE_VIEWS[view])
        away = (at - eye)[:2] / np.linalg.norm((at - eye)[:2])
        x, y, z = layout["target"]
        layout["target"] = (x + self.back_m * away[0], y + self.back_m * away[1], z)


@dataclass(frozen=True)
class TargetRaise(Variation):
    up_m: float = 0.0

    def apply_layout(self, layout, rng, view) -> None:
        x, y, z = layout["target"]
        layout["target"] = (x, y, z + self.up_m)


@dataclass(frozen=True)
class CameraTilt(Variation):
    deg: float = 0.0

    def apply_model(self, env) -> None:
        """Pitch the base camera about its own x axis; positive looks up. Wrist unchanged."""
        import mujoco

        half = np.radians(self.deg) / 2
        rot = np.array([np.cos(half), np.sin(half), 0.0, 0.0])
        out = np.zeros(4)
        mujoco.mju_mulQuat(out, env.model.cam_quat[env.h.base_cam].copy(), rot)
        env.model.cam_quat[env.h.base_cam] = out


def make_variation(cfg) -> Variation:
    """The variation object for a resolved disturbance block (see `config.DISTURBANCES`)."""
    kind = cfg.disturbance
    if kind == "none":
        return Variation()
    if kind == "distractor":
        return DistractorBottle(offset_mm=tuple(cfg.offset_mm))
    if kind == "cloth":
        return ClothColour(rgba=tuple(cfg.rgba))
    if kind == "target_shift":
        return TargetShift(back_m=cfg.back_mm / 1000)
    if kind == "target_raise":
        return TargetRaise(up_m=cfg.up_mm / 1000)
    if kind == "camera_tilt":
        return CameraTilt(deg=cfg.deg)
    raise ValueError(f"unknown disturbance {kind!r}; known: {', '.join(C.DISTURBANCES)}")
