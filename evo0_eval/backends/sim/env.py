"""One compiled task twin and the gripper that plays it: reset to a layout, step an action.

Actions are absolute: [tcp_x, tcp_y, tcp_z, yaw, opening_m]. The mocap target moves toward
the commanded pose at a bounded speed, updated a few times per control step (smooth for the
weld, cheap in Python), and physics advances with `mj_step(..., nstep)` in between.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np

from evo0_eval.backends.sim import config as C
from evo0_eval.backends.sim.scene import (
    MAX_OPENING,
    TABLE_HALF,
    TCP_OFFSET,
    Handles,
    base_spec,
    quat_yaw,
    yaw_quat,
)
from evo0_eval.backends.sim.scenes import SCENES
from evo0_eval.policies.base import Observation, check_action

ACTION_DIM = 5
MOCAP_UPDATES = 5  # mocap setpoints per control step
TCP_Z_RANGE = (0.028, 0.45)
MAX_YAW_RATE = 2.0  # rad/s
# Model fields disturbances and fixtures may change; restored from a pristine copy at reset.
_MUTABLE = (
    "body_pos",
    "body_quat",
    "geom_size",
    "geom_pos",
    "geom_rgba",
    "geom_aabb",
    "geom_rbound",
    "cam_quat",
    "cam_pos",
)


class SimEnv:
    action_dim = ACTION_DIM

    def __init__(
        self, task_sim: C.TaskSimBase, settings: C.ProtocolSim, flags: frozenset[str] = frozenset()
    ):
        self.task = SCENES.get(task_sim.scene)(task_sim, flags)
        self.settings = settings
        self._compile(base_spec(self.task.view), Handles)
        self._fracs = self._fractions[:, 0].tolist()
        self._geoms_of: dict[Any, Any] = {}
        self.layout: dict = {}

    def _compile(self, spec, handles) -> None:
        """Build the task into `spec`, compile it, and split control steps into substeps
        (shared by every embodiment)."""
        self.task.build(spec)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        self.h = handles.of(self.model)
        self._pristine = {k: getattr(self.model, k).copy() for k in _MUTABLE}
        n_sub = max(1, round(1.0 / (self.settings.control_hz * self.model.opt.timestep)))
        self.control_dt = n_sub * self.model.opt.timestep
        parts = min(MOCAP_UPDATES, n_sub)
        self._chunks = [n_sub // parts + (1 if i < n_sub % parts else 0) for i in range(parts)]
        self._fractions = np.cumsum(self._chunks)[:, None] / n_sub
        self.instruction = ""

    # Scene access used by tasks ----------------------------------------------------------

    def body_pos(self, name: str) -> np.ndarray:
        return self.data.body(name).xpos

    def body_quat(self, name: str) -> np.ndarray:
        return self.data.body(name).xquat

    def set_free(self, name: str, pos, quat=(1.0, 0.0, 0.0, 0.0)) -> None:
        adr = self.model.jnt_qposadr[self.model.joint(f"{name}_free").id]
        self.data.qpos[adr : adr + 3] = pos
        self.data.qpos[adr + 3 : adr + 7] = quat

    def set_fixture(self, body: str, pos) -> None:
        self.model.body(body).pos[:] = pos

    def set_platform(self, body: str, geom: str, xyz_top) -> None:
        """Move a platform so its top is at `xyz_top[2]`; resize its box down to the table."""
        x, y, top = xyz_top
        self.set_fixture(body, (x, y, top))
        g = self.model.geom(geom)
        half = max(top / 2, 0.001)
        g.size[2] = half
        g.pos[2] = -half
        self.model.geom_aabb[g.id, 3:] = g.size  # broadphase bounds must follow the new size
        self.model.geom_rbound[g.id] = float(np.linalg.norm(g.size))

    def geoms_of(self, body: str) -> np.ndarray:
        if body not in self._geoms_of:
            self._geoms_of[body] = np.flatnonzero(
                self.model.geom_bodyid == self.model.body(body).id
            )
        return self._geoms_of[body]

    def held(self, body: str) -> bool:
        """A finger pad touches the object: it has not been let go."""
        n = self.data.ncon
        if n == 0:
            return False
        pairs = np.stack([self.data.contact.geom1[:n], self.data.contact.geom2[:n]], axis=1)
        pad = np.isin(pairs, self.h.pad_geoms)
        obj = np.isin(pairs, self.geoms_of(body))
        return bool(np.any((pad[:, 0] & obj[:, 1]) | (pad[:, 1] & obj[:, 0])))

    # Episode -----------------------------------------------------------------------------

    def reset(self, layout: dict, disturbances, instruction: str) -> None:
        """Restore the pristine model, apply the layout then each disturbance, settle."""
        self._reset_scene(layout, disturbances, instruction)
        start = np.array([-0.2, 0.0, 0.25])
        self.data.mocap_pos[self.h.mocap] = start - (0.0, 0.0, TCP_OFFSET)
        self.data.mocap_quat[self.h.mocap] = yaw_quat(0.0)
        self.set_free("hand", self.data.mocap_pos[self.h.mocap])
        self.data.ctrl[self.h.grip_act] = MAX_OPENING / 2
        self.data.qpos[list(self.h.finger_qpos)] = MAX_OPENING / 2
        mujoco.mj_forward(self.model, self.data)

    def _reset_scene(self, layout: dict, disturbances, instruction: str) -> None:
        """The embodiment-independent part of reset: pristine model, layout, disturbances."""
        for k, v in self._pristine.items():
            getattr(self.model, k)[:] = v
        mujoco.mj_resetData(self.model, self.data)
        self.layout = layout
        self.instruction = self.task.instruction(instruction, layout)
        self.task.apply(self, layout)
        for var in disturbances:
            var.apply_model(self)

    def state(self) -> np.ndarray:
        d, h = self.data, self.h
        xmat = d.xmat[h.hand_body].reshape(3, 3)
        tcp = d.xpos[h.hand_body] + xmat[:, 2] * TCP_OFFSET
        opening = d.qpos[h.finger_qpos[0]] + d.qpos[h.finger_qpos[1]]
        return np.array([*tcp, quat_yaw(d.xquat[h.hand_body]), opening], dtype=np.float32)

    def privileged(self, episode_seed: int) -> dict:
        priv = self.task.privileged(self)
        priv["episode_seed"] = int(episode_seed)
        priv["camera"] = {
            "pos": self.data.cam_xpos[self.h.base_cam].tolist(),
            "xmat": self.data.cam_xmat[self.h.base_cam].tolist(),
        }
        return priv

    def step(self, action) -> np.ndarray:
        """Advance one control step toward the absolute target in `action` (PolicyError if it
        is malformed); returns the checked action. Scalar maths is plain Python: numpy's
        per-call overhead would otherwise rival the physics of these small scenes."""
        checked = check_action(action, ACTION_DIM)
        a = checked.tolist()
        d, h = self.data, self.h
        target = (
            _clamp(a[0], TABLE_HALF[0]),
            _clamp(a[1], TABLE_HALF[1]),
            min(max(a[2], TCP_Z_RANGE[0]), TCP_Z_RANGE[1]) - TCP_OFFSET,
        )
        start = d.mocap_pos[h.mocap].tolist()
        delta = [t - s for t, s in zip(target, start)]
        dist = math.sqrt(sum(x * x for x in delta))
        limit = self.settings.max_speed_mps * self.control_dt
        if dist > limit:
            delta = [x * limit / dist for x in delta]
        yaw_limit = MAX_YAW_RATE * self.control_dt
        yaw0 = quat_yaw(d.mocap_quat[h.mocap].tolist())
        dyaw = _clamp((a[3] - yaw0 + math.pi) % (2 * math.pi) - math.pi, yaw_limit)
        d.mocap_quat[h.mocap] = (math.cos((yaw0 + dyaw) / 2), 0.0, 0.0, math.sin((yaw0 + dyaw) / 2))
        d.ctrl[h.grip_act] = min(max(a[4], 0.0), MAX_OPENING) / 2
        for f, n in zip(self._fracs, self._chunks):
            d.mocap_pos[h.mocap] = (
                start[0] + f * delta[0],
                start[1] + f * delta[1],
                start[2] + f * delta[2],
            )
            mujoco.mj_step(self.model, d, nstep=n)
        return checked

    def observation(self, images: dict, episode_seed: int, privileged: bool) -> Observation:
        return Observation(
            images=images,
            state=self.state(),
            instruction=self.instruction,
            privileged=self.privileged(episode_seed) if privileged else None,
        )

    def still(self, tol: float = 0.02) -> bool:
        return bool(np.max(np.abs(self.data.qvel), initial=0.0) < tol)


def _clamp(x: float, bound: float) -> float:
    return min(max(x, -bound), bound)
