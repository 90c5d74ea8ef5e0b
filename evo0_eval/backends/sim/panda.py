"""The Franka Panda embodiment: the same task scenes, played by a Panda + Robotiq 2F-85 with
absolute joint-angle actions, as the paper's policies command it.

Action `[q1..q7, gripper]`: arm joint angles in radians (clipped to the joint limits, the
set-point moved at most at Franka's rated joint speeds) and the gripper in [0, 1], 0 open and
1 closed (DROID's convention, so openpi-style servers read state and action unchanged).
State: the measured `[q1..q7, gripper]`, float32.

The scene is the shared one from `scene.base_spec` with its mocap gripper removed and the
Panda attached (MjSpec attach), so tables, lights, base cameras, task objects and
disturbances are exactly those of the gripper embodiment. Cartesian policies (the scripted
doubles) drive it through `panda_ik.CartesianToJoint`.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from evo0_eval.backends.sim import config as C
from evo0_eval.backends.sim import panda_assets as A
from evo0_eval.backends.sim.env import SimEnv
from evo0_eval.backends.sim.scene import base_spec
from evo0_eval.backends.sim.scenes import SCENES
from evo0_eval.policies.base import Policy, check_action

ACTION_DIM = 8
PALM_MARGIN = 0.006  # clearance kept between the palm and the top of the object
GRIPPER_ELEMENTS = {
    "equality": ("hand_weld", "finger_mirror"),
    "actuator": ("grip",),
    "tendon": ("grip",),
    "body": ("hand", "hand_target"),
}


def panda_scene(view: str) -> mujoco.MjSpec:
    """The shared scene for `view` with the floating gripper swapped for a mounted Panda."""
    spec = base_spec(view)
    for kind, names in GRIPPER_ELEMENTS.items():
        for name in names:
            spec.delete(getattr(spec, kind)(name))
    x, y, _ = A.BASE_POS  # a pedestal from the floor to the table top under the robot
    spec.worldbody.add_geom(
        name="pedestal",
        type=mujoco.mjtGeom.mjGEOM_BOX,
        size=[0.11, 0.11, 0.375],
        pos=[x, y, -0.375],
        rgba=[0.3, 0.3, 0.32, 1],
    )
    A.attach_panda(spec)
    return spec


@dataclass(frozen=True)
class PandaHandles:
    """Ids looked up once per compiled model; field names shared with `scene.Handles` where
    tasks and disturbances read them (`cloth_geom`, `base_cam`, `wrist_cam`, `pad_geoms`)."""

    arm_qpos: np.ndarray
    arm_act: np.ndarray
    grip_act: int
    grip_tendon: int
    tcp_site: int
    base_cam: int
    wrist_cam: int
    cloth_geom: int
    pad_geoms: tuple[int, ...]

    @classmethod
    def of(cls, model: mujoco.MjModel) -> PandaHandles:
        joints = [model.joint(A.PREFIX + j).id for j in A.ARM_JOINTS]
        return cls(
            arm_qpos=np.array([model.jnt_qposadr[j] for j in joints]),
            arm_act=np.array([model.actuator(f"{A.PREFIX}actuator{i}").id for i in range(1, 8)]),
            grip_act=model.actuator(A.PREFIX + "fingers_actuator").id,
            grip_tendon=model.tendon(A.PREFIX + "split").id,
            tcp_site=model.site("tcp").id,
            base_cam=model.camera("base").id,
            wrist_cam=model.camera("wrist").id,
            cloth_geom=model.geom("cloth").id,
            pad_geoms=tuple(model.geom(A.PREFIX + g).id for g in A.PAD_GEOMS),
        )


class PandaEnv(SimEnv):
    """A task twin played by the Panda. Scene queries (`body_pos`, `set_free`, `held`,
    `privileged`, `still`, ...) are inherited from `SimEnv`; building, reset, state and step
    are the Panda's own."""

    action_dim = ACTION_DIM

    def __init__(
        self, task_sim: C.TaskSimBase, settings: C.ProtocolSim, flags: frozenset[str] = frozenset()
    ):
        from evo0_eval.backends.sim.panda_ik import PandaKinematics

        self.task = SCENES.get(task_sim.scene)(task_sim, flags)
        self.settings = settings
        self._compile(panda_scene(self.task.view), PandaHandles)
        self.lo, self.hi = self.model.actuator_ctrlrange[self.h.arm_act].T
        self.kinematics = PandaKinematics()  # for the IK adapter; home = TCP at the start pose
        self.home = self.kinematics.home
        self._geoms_of = {}
        self.layout: dict = {}
        self.instruction = ""

    def reset(self, layout: dict, disturbances, instruction: str) -> None:
        """Pristine model, layout, disturbances; the arm at home (TCP where the gripper starts)."""
        self._reset_scene(layout, disturbances, instruction)
        self.data.qpos[self.h.arm_qpos] = self.home
        self.data.ctrl[self.h.arm_act] = self.home
        self.data.ctrl[self.h.grip_act] = A.grip_ctrl(0.0)
        mujoco.mj_forward(self.model, self.data)

    def state(self) -> np.ndarray:
        grip = A.grip_state(self.data.ten_length[self.h.grip_tendon])
        return np.array([*self.data.qpos[self.h.arm_qpos], grip], dtype=np.float32)

    def privileged(self, episode_seed: int) -> dict:
        """As the gripper embodiment's, with the grasp height raised where the 2F-85's palm
        (only PALM_CLEARANCE above its fingertips, against 88 mm on the deep-jawed gripper)
        would land on the object's top, e.g. a bottle's neck."""
        priv = super().privileged(episode_seed)
        pick = priv["pick"]
        top = max(self._geom_top(g) for g in self.geoms_of(pick["name"]))
        pick["grasp_z"] = max(pick["grasp_z"], top - A.PALM_CLEARANCE + PALM_MARGIN)
        return priv

    def _geom_top(self, geom: int) -> float:
        """Highest point of an upright cylinder or box geom (the layout stands objects upright)."""
        size = self.model.geom_size[geom]
        half = size[1] if self.model.geom_type[geom] == mujoco.mjtGeom.mjGEOM_CYLINDER else size[2]
        return float(self.data.geom_xpos[geom][2] + half)

    def tcp(self) -> tuple[np.ndarray, np.ndarray]:
        """World position and rotation matrix of the tool centre point (between the pads)."""
        d = self.data
        site = self.h.tcp_site
        return d.site_xpos[site].copy(), d.site_xmat[site].reshape(3, 3).copy()

    def step(self, action) -> np.ndarray:
        """One control step toward absolute joint angles; the set-point is interpolated over
        the physics sub-steps and never moves faster than the rated joint speeds. Returns the
        checked action (PolicyError if it is malformed), as `SimEnv.step` does."""
        a = check_action(action, ACTION_DIM)
        d, h = self.data, self.h
        start = d.ctrl[h.arm_act].copy()
        limit = A.MAX_JOINT_SPEED * self.control_dt
        delta = np.clip(np.clip(a[:7], self.lo, self.hi) - start, -limit, limit)
        d.ctrl[h.grip_act] = A.grip_ctrl(a[7])
        for q, n in zip(start + self._fractions * delta, self._chunks):
            d.ctrl[h.arm_act] = q
            mujoco.mj_step(self.model, d, nstep=n)
        return a


def make_env(
    task_sim: C.TaskSimBase, settings: C.ProtocolSim, flags: frozenset[str] = frozenset()
) -> SimEnv:
    """The env for the protocol's `sim.embodiment` (gripper, the default, or panda)."""
    if getattr(settings, "embodiment", "gripper") == "panda":
        A.asset_dir()  # the one-line install hint before any MuJoCo work
        return PandaEnv(task_sim, settings, flags)
    return SimEnv(task_sim, settings, flags)


def embodied_policy(policy: Policy, env: SimEnv) -> Policy:
    """On the Panda, scripted doubles (which plan in Cartesian space) go through the IK
    adapter; real policies (remote, torch) already speak its joint-angle actions, and on the
    gripper embodiment nothing changes. Cheap enough to call per trial: the adapter borrows
    the env's kinematics model (a private copy, never the simulated one)."""
    from evo0_eval.backends.sim.panda_ik import CartesianToJoint

    if (
        not isinstance(env, PandaEnv)
        or not policy.is_test_double
        or isinstance(policy, CartesianToJoint)
    ):
        return policy
    return CartesianToJoint(policy, env.control_dt, env.settings.max_speed_mps, env.kinematics)
