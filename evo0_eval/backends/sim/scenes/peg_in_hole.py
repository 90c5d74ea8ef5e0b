"""Peg into the instructed one of three tight holes.

MuJoCo collides meshes as their convex hulls, so a hole can't be a mesh: each hole is four
boxes (two walls across, two along), with filler boxes joining neighbouring holes.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from evo0_eval.backends.sim.config import Range, TaskSimBase
from evo0_eval.backends.sim.scene import add_free_body, add_static_box
from evo0_eval.backends.sim.scenes.base import SceneTask, register_scene, uniform_m

PEG_R, PEG_HH = 0.011, 0.05
BLOCK_H, WALL = 0.04, 0.012
HOLES = ("left", "middle", "right")  # as seen from the side camera: left is -x
BLOCK_RGBA = (0.55, 0.55, 0.6, 1)


class PegSim(TaskSimBase):
    scene: Literal["peg_in_hole"] = "peg_in_hole"
    holes_x_mm: Range = (70.0, 120.0)
    holes_y_mm: Range = (-30.0, 30.0)
    clearance_mm: float = Field(2.0, ge=0.5, le=10)
    depth_mm: float = Field(20.0, gt=0, le=35, description="insertion counted as success")
    hole_spacing_mm: float = Field(60.0, ge=45, le=120)


@register_scene
class PegInHole(SceneTask):
    name = "peg_in_hole"
    config_model = PegSim
    params: PegSim  # the validated sim block (SceneTask types it as the base)
    check_names = frozenset({"grasped", "success"})
    objects = ("peg",)
    pick = "peg"
    _half_height = {"peg": PEG_HH}  # noqa: RUF012  read-only, per scene class

    @property
    def half_gap(self) -> float:
        return PEG_R + self.params.clearance_mm / 1000

    def hole_offsets(self) -> list[float]:
        s = self.params.hole_spacing_mm / 1000
        return [-s, 0.0, s]

    def build(self, spec) -> None:
        add_free_body(spec, "peg", "cylinder", (PEG_R, PEG_HH), [0.95, 0.55, 0.1, 1], 0.05)
        block = spec.worldbody.add_body(name="holes", pos=[0.1, 0, 0])
        a, t, hz = self.half_gap, WALL, BLOCK_H / 2
        xs = self.hole_offsets()
        for i, cx in enumerate(xs):
            for sign, tag in ((1, "far"), (-1, "near")):
                add_static_box(
                    spec,
                    f"hole{i}_{tag}",
                    (a + t, t / 2, hz),
                    (cx, sign * (a + t / 2), hz),
                    BLOCK_RGBA,
                    body=block,
                )
            for sign, tag in ((-1, "l"), (1, "r")):
                add_static_box(
                    spec,
                    f"hole{i}_{tag}",
                    (t / 2, a, hz),
                    (cx + sign * (a + t / 2), 0, hz),
                    BLOCK_RGBA,
                    body=block,
                )
        for i in range(len(xs) - 1):
            inner, outer = xs[i] + a + t, xs[i + 1] - a - t
            if outer - inner > 1e-4:
                add_static_box(
                    spec,
                    f"filler{i}",
                    ((outer - inner) / 2, a + t, hz),
                    ((inner + outer) / 2, 0, hz),
                    BLOCK_RGBA,
                    body=block,
                )

    def sample(self, rng) -> dict:
        p = self.params
        return {
            "peg": (uniform_m(rng, p.object_x_mm), uniform_m(rng, p.object_y_mm)),
            "holes": (uniform_m(rng, p.holes_x_mm), uniform_m(rng, p.holes_y_mm), 0.0),
            "hole": int(rng.integers(len(HOLES))),
        }

    def apply(self, env, layout) -> None:
        super().apply(env, layout)
        env.set_fixture("holes", layout["holes"])

    def instruction(self, text: str, layout: dict) -> str:
        hole = HOLES[layout["hole"]]
        return text.replace("{hole}", hole) if "{hole}" in text else f"{text} ({hole} hole)"

    def hole_xy(self, layout) -> np.ndarray:
        x, y, _ = layout["holes"]
        return np.array([x + self.hole_offsets()[layout["hole"]], y])

    def grasp_z(self, env) -> float:
        return float(env.body_pos("peg")[2] + PEG_HH - 0.027)

    def place(self, env) -> dict:
        x, y = self.hole_xy(env.layout)
        return {"pos": [float(x), float(y), PEG_HH + 0.002]}

    def checks(self, env, memo) -> tuple[dict, dict]:
        pos = env.body_pos("peg")
        depth = BLOCK_H - (pos[2] - PEG_HH)
        off = np.abs(pos[:2] - self.hole_xy(env.layout))
        inside = bool(np.all(off <= self.half_gap))
        ok = inside and depth >= self.params.depth_mm / 1000 and self.upright(env, "peg")
        return (
            {"grasped": "peg" in memo["lifted"], "success": ok},
            {
                "depth_mm": round(float(depth) * 1000, 2),
                "in_hole": inside,
                "offset_mm": round(float(np.linalg.norm(off)) * 1000, 2),
                "hole": HOLES[env.layout["hole"]],
            },
        )
