"""Damped-least-squares IK for the Panda, and the adapter that lets Cartesian policies (the
scripted doubles: target xyz + yaw + opening) drive the joint-angle Panda.

The adapter owns a kinematics-only copy of the Panda (its own model and data, never the
env's), mounted exactly where the env mounts it, so a policy never touches the simulation
it is being scored in. The tool points straight down; yaw turns it about the vertical.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from evo0_eval.backends.sim import panda_assets as A
from evo0_eval.policies.base import Observation, Policy, check_action

CARTESIAN_DIM = 5  # [tcp_x, tcp_y, tcp_z, yaw, opening_m], as the gripper embodiment takes
TABLE_HALF = (0.45, 0.35)
TCP_Z_RANGE = (0.028, 0.45)
MAX_YAW_RATE = 2.0  # rad/s


def down_quat(yaw: float) -> np.ndarray:
    """Tool frame pointing down (z = -world z), fingers closing along the yawed world y axis:
    a half turn about y, then `yaw` about the vertical."""
    c, s = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.array([0.0, -s, c, 0.0])  # (c, 0, 0, s) * (0, 0, 1, 0)


def frame_yaw(xmat: np.ndarray) -> float:
    """Yaw of a tool frame from its rotation matrix (the closing axis is its y column)."""
    y = np.asarray(xmat, float).reshape(3, 3)[:, 1]
    return float(np.arctan2(-y[0], y[1]))


@dataclass(frozen=True)
class IKResult:
    q: np.ndarray
    pos_err: float  # metres
    rot_err: float  # radians
    iterations: int


class PandaKinematics:
    """Forward kinematics and DLS IK of the tool centre point on a private Panda model."""

    def __init__(self):
        import mujoco

        spec = mujoco.MjSpec()
        A.attach_panda(spec)
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.qadr = np.array([m.jnt_qposadr[m.joint(A.PREFIX + j).id] for j in A.ARM_JOINTS])
        self.dadr = np.array([m.jnt_dofadr[m.joint(A.PREFIX + j).id] for j in A.ARM_JOINTS])
        self.lo, self.hi = m.jnt_range[[m.joint(A.PREFIX + j).id for j in A.ARM_JOINTS]].T
        self.site = m.site("tcp").id
        self.body = int(m.site_bodyid[self.site])
        self.home = self.solve(np.array([-0.2, 0.0, 0.25]), 0.0, A.HOME_Q, iters=200).q

    def fk(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(tcp position, tcp rotation matrix 3x3) for arm joint angles `q`."""
        import mujoco

        self.data.qpos[self.qadr] = q
        mujoco.mj_kinematics(self.model, self.data)
        d = self.data
        return d.site_xpos[self.site].copy(), d.site_xmat[self.site].reshape(3, 3).copy()

    def _errors(self, pos, quat) -> np.ndarray:
        import mujoco

        cur = np.zeros(4)
        mujoco.mju_mat2Quat(cur, self.data.site_xmat[self.site])
        conj, diff, rot = np.zeros(4), np.zeros(4), np.zeros(3)
        mujoco.mju_negQuat(conj, cur)
        mujoco.mju_mulQuat(diff, quat, conj)
        mujoco.mju_quat2Vel(rot, diff, 1.0)  # world-frame rotation that takes cur onto quat
        return np.concatenate([pos - self.data.site_xpos[self.site], rot])

    def solve(
        self,
        pos,
        yaw: float,
        q0,
        iters: int = 30,
        tol_pos: float = 5e-4,
        tol_rot: float = 5e-3,
        damping: float = 0.05,
        null_gain: float = 0.05,
    ) -> IKResult:
        """Joint angles putting the TCP at `pos`, pointing down at `yaw`, starting from `q0`.

        Damped least squares, dq = Jᵀ(JJᵀ + λ²I)⁻¹e, stays finite near singularities; the
        redundant seventh degree of freedom is pulled toward the home posture through the
        (nearly exact) null-space projector, so the elbow does not wander and the task is not
        disturbed. The parallel jaw is symmetric, so `yaw` and `yaw + π` are the same grasp:
        whichever is nearer is used (keeps the last joint off its limits). A start already
        within tolerance is returned unchanged, so a resting target gives bit-identical
        actions (the runner's idle test relies on it).
        """
        import mujoco

        target = np.asarray(pos, float)
        q = np.clip(np.asarray(q0, float).copy(), self.lo, self.hi)
        _, rot0 = self.fk(q)
        turn = (yaw - frame_yaw(rot0) + np.pi / 2) % np.pi - np.pi / 2  # nearest of yaw, yaw+π
        quat = down_quat(frame_yaw(rot0) + turn)
        home = getattr(self, "home", A.HOME_Q)
        jacp, jacr = np.zeros((3, self.model.nv)), np.zeros((3, self.model.nv))
        eye6 = np.eye(6)
        err = np.zeros(6)
        for it in range(iters + 1):
            if it:
                self.fk(q)
            err = self._errors(target, quat)
            done = np.linalg.norm(err[:3]) < tol_pos and np.linalg.norm(err[3:]) < tol_rot
            if done or it == iters:
                break
            mujoco.mj_comPos(self.model, self.data)
            mujoco.mj_jac(
                self.model, self.data, jacp, jacr, self.data.site_xpos[self.site], self.body
            )
            jac = np.vstack([jacp[:, self.dadr], jacr[:, self.dadr]])
            jjt = jac @ jac.T
            dq = jac.T @ np.linalg.solve(jjt + damping**2 * eye6, err)
            bias = null_gain * (home - q)
            dq += bias - jac.T @ np.linalg.solve(jjt + 1e-6 * eye6, jac @ bias)
            step = np.max(np.abs(dq))
            q = np.clip(q + (dq * 0.3 / step if step > 0.3 else dq), self.lo, self.hi)
        return IKResult(q, float(np.linalg.norm(err[:3])), float(np.linalg.norm(err[3:])), it)


class CartesianToJoint(Policy):
    """Wraps a Cartesian policy for the Panda: joint state in, joint-angle action out.

    The inner policy sees the gripper embodiment's state `[x, y, z, yaw, opening]` (forward
    kinematics of the measured joints) and answers with an absolute Cartesian target. The
    adapter moves a set-point toward it along a straight line at `max_speed_mps` (as the
    gripper embodiment's mocap does), and solves IK for that set-point, warm-started from the
    previous solution: `[q1..q7, gripper]`, gripper 0 open .. 1 closed.
    """

    needs_images = False
    is_test_double = False

    def __init__(
        self,
        inner: Policy,
        control_dt: float,
        max_speed_mps: float = 0.3,
        kinematics: PandaKinematics | None = None,
    ):
        self.inner = inner
        self.uri = inner.uri
        self.needs_images, self.is_test_double = inner.needs_images, inner.is_test_double
        self.depth_cameras = tuple(getattr(inner, "depth_cameras", ()))  # e.g. vision-fused
        self.kin = kinematics or PandaKinematics()
        self.dt, self.speed = float(control_dt), float(max_speed_mps)
        self.last_ik: IKResult | None = None
        self._set: np.ndarray | None = None  # Cartesian set-point [x, y, z, yaw]
        self._q: np.ndarray | None = None

    def reset(self, task: str, instruction: str) -> None:
        self.inner.reset(task, instruction)
        self.needs_images = self.inner.needs_images  # a learned policy says it step by step
        self._set, self._q, self.last_ik = None, None, None

    def cartesian_state(self, state) -> np.ndarray:
        s = np.asarray(state, float)
        pos, rot = self.kin.fk(s[:7])
        return np.array([*pos, frame_yaw(rot), A.MAX_OPENING * (1.0 - s[7])], dtype=np.float32)

    def act(self, observation: Observation) -> np.ndarray:
        q = np.asarray(observation.state, float)[:7]
        cstate = self.cartesian_state(observation.state)
        inner_obs = Observation(
            observation.images, cstate, observation.instruction, observation.privileged
        )
        a = check_action(self.inner.act(inner_obs), CARTESIAN_DIM)
        self.needs_images = self.inner.needs_images  # whether the NEXT step renders
        if self._set is None:
            self._set, self._q = cstate[:4].astype(float), q
        self._set = self._advance(self._set, a)
        self.last_ik = self.kin.solve(self._set[:3], self._set[3], self._q)
        self._q = self.last_ik.q
        grip = 1.0 - float(np.clip(a[4], 0.0, A.MAX_OPENING)) / A.MAX_OPENING
        return np.array([*self._q, grip])

    def _advance(self, current: np.ndarray, a: np.ndarray) -> np.ndarray:
        """One control step of the set-point toward the (clipped) target, speed-limited."""
        goal = np.array(
            [
                np.clip(a[0], -TABLE_HALF[0], TABLE_HALF[0]),
                np.clip(a[1], -TABLE_HALF[1], TABLE_HALF[1]),
                np.clip(a[2], *TCP_Z_RANGE),
            ]
        )
        delta = goal - current[:3]
        dist, limit = float(np.linalg.norm(delta)), self.speed * self.dt
        if dist > limit:
            delta *= limit / dist
        dyaw = (a[3] - current[3] + np.pi) % (2 * np.pi) - np.pi
        dyaw = float(np.clip(dyaw, -MAX_YAW_RATE * self.dt, MAX_YAW_RATE * self.dt))
        return np.array([*(current[:3] + delta), current[3] + dyaw])

    def close(self) -> None:
        self.inner.close()
