"""Table-top twins: the cylinder on a five-ring target, and the middle of three bottles.

The three bottles stand in a row along the base camera's ray, so picking the middle one
without brushing a neighbour is a depth-perception problem, as in the paper's Task 3.
"""

from __future__ import annotations

import mujoco
import numpy as np

from evo0_eval.backends.sim.scene import add_free_body, add_visual_disc
from evo0_eval.backends.sim.tasks.base import SceneTask, uniform_m

CYL_R, CYL_HH = 0.02, 0.04
BOTTLE_R, BOTTLE_HH = 0.03, 0.075
RING_COLOURS = ((0.9, 0.9, 0.9, 1), (0.2, 0.35, 0.8, 1))


def add_bottle(spec, name: str, rgba, radius=BOTTLE_R, half_height=BOTTLE_HH, mass=0.3):
    """A bottle: a body cylinder with a neck; the body geom carries the object's name."""
    body = add_free_body(spec, name, "cylinder", (radius, half_height), rgba, mass)
    body.add_geom(name=f"{name}_neck", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
                  size=[radius * 0.4, 0.02, 0], pos=[0, 0, half_height + 0.02], rgba=rgba,
                  mass=mass * 0.05)
    return body


class Centering(SceneTask):
    objects = ("cylinder",)
    pick = "cylinder"
    _half_height = {"cylinder": CYL_HH}

    def build(self, spec) -> None:
        add_free_body(spec, "cylinder", "cylinder", (CYL_R, CYL_HH), [0.85, 0.2, 0.15, 1], 0.1)
        target = spec.worldbody.add_body(name="target", pos=[0.1, 0, 0])
        radii = [r / 1000 for r in self.params.rings_mm]
        for i, r in enumerate(reversed(radii)):  # outermost lowest, so inner rings show on top
            add_visual_disc(target, f"ring{len(radii) - i}", r, 0.0006 * (i + 1),
                            RING_COLOURS[i % 2])

    def sample(self, rng) -> dict:
        p = self.params
        return {"cylinder": (uniform_m(rng, p.object_x_mm), uniform_m(rng, p.object_y_mm)),
                "target": (uniform_m(rng, p.target_x_mm), uniform_m(rng, p.target_y_mm), 0.0)}

    def apply(self, env, layout) -> None:
        super().apply(env, layout)
        env.set_fixture("target", layout["target"])

    def grasp_z(self, env) -> float:
        return float(env.body_pos("cylinder")[2] + CYL_HH - 0.03)

    def place(self, env) -> dict:
        x, y, z = env.layout["target"]
        return {"pos": [x, y, z + CYL_HH]}

    def ring(self, dist_m: float) -> int:
        """5 for the innermost ring … 1 for the outermost, 0 outside all rings."""
        radii = [r / 1000 for r in self.params.rings_mm]
        inside = [i for i, r in enumerate(radii) if dist_m <= r]
        return len(radii) - inside[0] if inside else 0

    def checks(self, env, memo) -> tuple[dict, dict]:
        pos = env.body_pos("cylinder")
        dist = float(np.linalg.norm(pos[:2] - np.asarray(env.layout["target"][:2])))
        grasped = "cylinder" in memo["lifted"]
        upright = self.upright(env, "cylinder")
        ring = self.ring(dist) if grasped and upright else 0
        n = len(self.params.rings_mm)
        return ({"ring": ring, "grasped": grasped, "success": ring == n},
                {"distance_mm": round(dist * 1000, 2), "upright": upright})


class MiddleBottle(SceneTask):
    objects = ("bottle_near", "bottle_middle", "bottle_far")
    pick = "bottle_middle"
    _half_height = {n: BOTTLE_HH for n in objects}

    def build(self, spec) -> None:
        for name, rgba in zip(self.objects, ([0.2, 0.6, 0.3, 1], [0.9, 0.6, 0.1, 1],
                                             [0.3, 0.4, 0.8, 1])):
            add_bottle(spec, name, rgba)

    def sample(self, rng) -> dict:
        p = self.params
        x, y = uniform_m(rng, p.object_x_mm), uniform_m(rng, p.object_y_mm)
        s = p.spacing_mm / 1000  # the row runs along +y, away from the side camera
        return {"bottle_near": (x, y - s), "bottle_middle": (x, y), "bottle_far": (x, y + s)}

    def grasp_z(self, env) -> float:
        return float(env.body_pos("bottle_middle")[2] + 0.04)

    def privileged(self, env) -> dict:
        priv = super().privileged(env)
        priv["lift_m"] = self.params.lift_mm / 1000 + 0.01
        return priv

    def checks(self, env, memo) -> tuple[dict, dict]:
        p = self.params
        rise = float(env.body_pos("bottle_middle")[2] - memo["start"]["bottle_middle"][2])
        lifted = rise >= p.lift_mm / 1000
        moved = {n: float(np.linalg.norm(env.body_pos(n)[:2] - memo["start"][n][:2]))
                 for n in ("bottle_near", "bottle_far")}
        calm = all(m <= p.moved_mm / 1000 for m in moved.values()) and all(
            self.upright(env, n, p.upright_deg) for n in moved)
        return ({"grasped": "bottle_middle" in memo["lifted"], "success": lifted and calm},
                {"lift_mm": round(rise * 1000, 2), "neighbours_ok": calm,
                 **{f"{n}_moved_mm": round(v * 1000, 2) for n, v in moved.items()}})
