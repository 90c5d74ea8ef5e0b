"""What a scene (task twin) provides: its config model, the checks it can score and the
features disturbances may need, objects, a sampled layout, privileged poses, and its checks.

A layout is plain numbers sampled from one explicit generator (pure, testable without
MuJoCo); `apply` writes it into model and data at reset. Static fixtures (targets, shelves,
hole blocks) are bodies without joints whose `body_pos` is set per trial, so one compiled
model serves every trial of a task.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from evo0_eval.backends.sim import config as C
from evo0_eval.backends.sim.registry import Registry
from evo0_eval.backends.sim.scene import tilt_deg

# Failure tags a sim trial may carry (scene checks, plus `timeout`): `SIM_TAGS` in
# evo0_eval/protocol/sim_tags.py; a sim run accepts them whether or not the protocol's
# `failure_tags` lists them, and so does `import`.
LIFTED_M = 0.015  # an object this far above its start height has been picked up
UPRIGHT_DEG = 20.0


def _scene_name(cls) -> str:
    name = cls.name
    if cls.config_model.model_fields["scene"].default != name:
        raise ValueError(f"scene {name!r}: its config_model's scene literal must be {name!r}")
    return name


SCENES: Registry[SceneTask] = Registry("scene", "evo0_eval.backends.sim.scenes", _scene_name)
register_scene = SCENES.register


def uniform_m(rng: np.random.Generator, range_mm) -> float:
    lo, hi = range_mm
    return float(rng.uniform(lo, hi)) / 1000.0


class SceneTask(ABC):
    """One task twin. Subclasses name their free objects; `pick` is the one to grasp.

    Declared per scene, and nowhere else: `name` (the `scene:` key), `config_model` (its
    typed sim block, whose `scene` literal is `name`), `check_names` (what it can score:
    "ring" for a rings score, the rest usable as stages; "success" for a binary score) and
    `features` (what disturbances may need: "target" a movable target, "platform" a raisable
    one, "distractor" a slot for a distractor bottle; see `Disturbance.needs`).
    """

    name: ClassVar[str]
    config_model: ClassVar[type[C.TaskSimBase]]
    check_names: ClassVar[frozenset[str]]
    features: ClassVar[frozenset[str]] = frozenset()
    view = "side"
    objects: tuple[str, ...] = ()
    pick = ""
    _half_height: ClassVar[dict[str, float]]  # per free object, for `rest_z`

    def __init__(self, params: C.TaskSimBase, flags: frozenset[str] = frozenset()):
        self.params, self.flags = params, flags

    @abstractmethod
    def build(self, spec) -> None:
        """Add this task's bodies to the shared scene."""

    @abstractmethod
    def sample(self, rng: np.random.Generator) -> dict:
        """The initial layout: object xy positions, target pose, task choices."""

    def apply(self, env, layout: dict) -> None:
        """Place free objects upright at their layout xy; subclasses add fixtures."""
        for name in self.objects:
            if name in layout:
                x, y = layout[name]
                env.set_free(name, (x, y, self.rest_z(name)))

    def rest_z(self, name: str) -> float:
        return float(self._half_height[name])

    @abstractmethod
    def grasp_z(self, env) -> float:
        """TCP height for grasping the pick object where it stands now."""

    def place(self, env) -> dict | None:
        """Where the pick object's centre should end up; None for lift-only tasks."""
        return None

    def instruction(self, text: str, layout: dict) -> str:
        return text

    def privileged(self, env) -> dict:
        pos = env.body_pos(self.pick)
        return {
            "pick": {"name": self.pick, "pos": pos.tolist(), "grasp_z": self.grasp_z(env)},
            "place": self.place(env),
            "objects": {
                n: {"pos": env.body_pos(n).tolist(), "quat": env.body_quat(n).tolist()}
                for n in self.objects
                if n in env.layout
            },
        }

    def start_tracking(self, env) -> dict:
        return {
            "start": {n: env.body_pos(n).copy() for n in self.objects if n in env.layout},
            "first_lifted": None,
            "lifted": set(),
        }

    def track(self, env, memo: dict) -> None:
        """Called after every control step: remember which objects were ever lifted, first one first."""
        for name, start in memo["start"].items():
            if name not in memo["lifted"] and env.body_pos(name)[2] > start[2] + LIFTED_M:
                memo["lifted"].add(name)
                memo["first_lifted"] = memo["first_lifted"] or name

    @abstractmethod
    def checks(self, env, memo: dict) -> tuple[dict, dict]:
        """(named results usable as score stages, metrics stored with the outcome)."""

    def failure_tags(self, env, memo: dict, checks: dict) -> list[str]:
        """Why a trial failed, from the scene's own state (see `protocol.sim_tags`); [] on success.
        Scenes with more specific failure modes override this."""
        if checks.get("success"):
            return []
        first = memo.get("first_lifted")
        tags = ["wrong_object"] if first is not None and first != self.pick else []
        if self.pick not in memo["lifted"]:
            return [*tags, "not_grasped"]
        if self.upright(env, self.pick):
            return [*tags, "off_target"]
        return [*tags, "dropped"]

    # Helpers shared by the task families ------------------------------------------------

    def upright(self, env, name: str, limit: float = UPRIGHT_DEG) -> bool:
        return tilt_deg(env.body_quat(name)) < limit

    def resting_on(
        self, env, name: str, spot_xy, top_z: float, radius: float
    ) -> tuple[bool, float]:
        """Object centred within `radius` of `spot_xy`, standing on a surface at `top_z`, let go."""
        pos = env.body_pos(name)
        dist = float(np.linalg.norm(pos[:2] - np.asarray(spot_xy)))
        seated = abs(pos[2] - self.rest_z(name) - top_z) < 0.01
        ok = dist <= radius and seated and self.upright(env, name) and not env.held(name)
        return ok, dist
