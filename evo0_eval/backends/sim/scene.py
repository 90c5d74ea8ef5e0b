"""The shared scene: table, lights, base + wrist cameras and a mocap-welded parallel-jaw gripper.

The gripper follows MuJoCo's "Preventing slip" guidance (stiff weld, elliptic cones, high
impratio, soft-finger pads) so that grasps hold without a full arm. Tasks add their objects to
the `MjSpec` this module returns; nothing here knows about any particular task. MuJoCo is
imported on first use (`load_mujoco`), after the GL backend is chosen, so that scene modules can be
imported by `validate` without it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from evo0_eval.backends.sim.gl import ensure_gl_backend

if TYPE_CHECKING:  # imported by load_mujoco, after the GL backend is chosen
    import mujoco


def load_mujoco():
    ensure_gl_backend()
    import mujoco

    return mujoco


# Tool centre point (between the pads) relative to the hand body origin, metres.
TCP_OFFSET = -0.08
MAX_OPENING = 0.09  # pad-to-pad distance when fully open
TABLE_HALF = (0.45, 0.35)

_BASE_XML = """
<mujoco model="evo0_sim">
  <compiler angle="radian" autolimits="true"/>
  <option timestep="0.002" integrator="implicitfast" cone="elliptic" impratio="10"/>
  <visual>
    <quality offsamples="0" shadowsize="0"/>
    <global offwidth="640" offheight="480"/>
    <headlight ambient="0.35 0.35 0.35" diffuse="0.45 0.45 0.45" specular="0.05 0.05 0.05"/>
  </visual>
  <default>
    <geom solref="0.004 1" solimp="0.95 0.99 0.001"/>
    <default class="visual"><geom contype="0" conaffinity="0" group="2"/></default>
    <default class="pad">
      <geom type="box" size="0.012 0.005 0.03" friction="1.5 0.02 0.002" condim="4"
            mass="0.03" rgba="0.15 0.15 0.15 1"/>
    </default>
  </default>
  <asset>
    <texture name="sky" type="skybox" builtin="gradient" rgb1="0.62 0.7 0.8" rgb2="0.2 0.22 0.26"
             width="64" height="64"/>
  </asset>
  <worldbody>
    <light name="key" directional="true" castshadow="false" pos="0.3 -0.3 2" dir="-0.15 0.15 -1"
           diffuse="0.55 0.55 0.55"/>
    <geom name="floor" type="plane" size="2 2 0.05" pos="0 0 -0.75" rgba="0.32 0.32 0.34 1"/>
    <geom name="cloth" type="box" size="0.45 0.35 0.02" pos="0 0 -0.02" rgba="0.86 0.85 0.82 1"/>
    <body name="hand_target" mocap="true" pos="0 0 0.3">
      <geom class="visual" type="sphere" size="0.004" rgba="0 1 0 0" group="5"/>
    </body>
    <body name="hand" pos="0 0 0.3" gravcomp="1">
      <freejoint name="hand_free"/>
      <geom name="palm" type="box" size="0.02 0.065 0.012" pos="0 0 0.02" mass="0.4"
            rgba="0.25 0.25 0.28 1"/>
      <body name="finger_l" pos="0 0 -0.065" gravcomp="1">
        <joint name="finger_l" type="slide" axis="0 1 0" range="0 0.045" damping="2"/>
        <geom name="pad_l" class="pad" pos="0 0.005 -0.015"/>
      </body>
      <body name="finger_r" pos="0 0 -0.065" gravcomp="1">
        <joint name="finger_r" type="slide" axis="0 -1 0" range="0 0.045" damping="2"/>
        <geom name="pad_r" class="pad" pos="0 -0.005 -0.015"/>
      </body>
    </body>
  </worldbody>
  <equality>
    <weld name="hand_weld" body1="hand" body2="hand_target" solref="0.01 1"
          solimp="0.95 0.99 0.001"/>
    <joint name="finger_mirror" joint1="finger_l" joint2="finger_r" solref="0.005 1"
           solimp="0.95 0.99 0.001"/>
  </equality>
  <tendon>
    <fixed name="grip"><joint joint="finger_l" coef="0.5"/><joint joint="finger_r" coef="0.5"/></fixed>
  </tendon>
  <actuator>
    <position name="grip" tendon="grip" kp="600" kv="20" forcerange="-40 40" ctrlrange="0 0.045"/>
  </actuator>
</mujoco>
"""

# Camera poses: eye, look-at target. Side view for the five tasks, frontal for robustness.
BASE_VIEWS = {
    "side": ((0.0, -0.72, 0.4), (0.0, 0.0, 0.07)),
    "frontal": ((0.7, 0.0, 0.42), (0.0, 0.0, 0.06)),
}
WRIST_EYE, WRIST_AT = (-0.075, 0.0, 0.03), (0.0, 0.0, -0.13)


def look_at_quat(eye, target, up=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Quaternion (w, x, y, z) of a MuJoCo camera at `eye` looking at `target` (it looks along -z)."""
    mujoco = load_mujoco()
    eye, target, up = (np.asarray(v, dtype=float) for v in (eye, target, up))
    back = eye - target
    back /= np.linalg.norm(back)
    right = np.cross(up, back)
    if np.linalg.norm(right) < 1e-9:
        right = np.cross((0.0, 1.0, 0.0), back)
    right /= np.linalg.norm(right)
    upv = np.cross(back, right)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.column_stack([right, upv, back]).ravel())
    return quat


def base_spec(view: str) -> mujoco.MjSpec:
    """A fresh spec of the shared scene with the base camera for `view` ("side" or "frontal")."""
    mujoco = load_mujoco()
    spec = mujoco.MjSpec.from_string(_BASE_XML)
    eye, at = BASE_VIEWS[view]
    spec.worldbody.add_camera(name="base", pos=eye, quat=look_at_quat(eye, at), fovy=50)
    hand = spec.body("hand")
    hand.add_camera(
        name="wrist",
        pos=WRIST_EYE,
        quat=look_at_quat(WRIST_EYE, WRIST_AT, up=(1.0, 0.0, 0.0)),
        fovy=75,
    )
    return spec


def add_free_body(
    spec: mujoco.MjSpec, name: str, shape: str, size, rgba, mass: float, pos=(0.0, 0.0, 0.0)
) -> mujoco.MjsBody:
    """A free object (cylinder or box) with a single collision geom named like its body."""
    mujoco = load_mujoco()
    body = spec.worldbody.add_body(name=name, pos=pos)
    body.add_freejoint(name=f"{name}_free")
    geom_type = {"cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER, "box": mujoco.mjtGeom.mjGEOM_BOX}
    body.add_geom(
        name=name,
        type=geom_type[shape],
        size=list(size) + [0] * (3 - len(size)),
        rgba=rgba,
        mass=mass,
    )
    return body


def add_static_box(spec: mujoco.MjSpec, name: str, half, pos, rgba, body=None) -> None:
    mujoco = load_mujoco()
    parent = body if body is not None else spec.worldbody
    parent.add_geom(
        name=name, type=mujoco.mjtGeom.mjGEOM_BOX, size=list(half), pos=list(pos), rgba=list(rgba)
    )


def add_visual_disc(parent, name: str, radius: float, z: float, rgba) -> None:
    """A flat marker (target ring, shelf spot) that is seen but never collides."""
    mujoco = load_mujoco()
    parent.add_geom(
        name=name,
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[radius, 0.0005, 0],
        pos=[0, 0, z],
        rgba=list(rgba),
        contype=0,
        conaffinity=0,
        group=2,
    )


@dataclass(frozen=True)
class Handles:
    """Ids the env needs every step, looked up once per compiled model."""

    hand_body: int
    hand_qpos: int
    mocap: int
    finger_qpos: tuple[int, int]
    grip_act: int
    base_cam: int
    wrist_cam: int
    cloth_geom: int
    pad_geoms: tuple[int, int]

    @classmethod
    def of(cls, model) -> Handles:
        def jnt(name):
            return int(model.jnt_qposadr[model.joint(name).id])

        return cls(
            hand_body=model.body("hand").id,
            hand_qpos=jnt("hand_free"),
            mocap=int(model.body_mocapid[model.body("hand_target").id]),
            finger_qpos=(jnt("finger_l"), jnt("finger_r")),
            grip_act=model.actuator("grip").id,
            base_cam=model.camera("base").id,
            wrist_cam=model.camera("wrist").id,
            cloth_geom=model.geom("cloth").id,
            pad_geoms=(model.geom("pad_l").id, model.geom("pad_r").id),
        )


def yaw_quat(yaw: float) -> np.ndarray:
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def quat_yaw(quat) -> float:
    w, x, y, z = (float(v) for v in quat)
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def tilt_deg(quat) -> float:
    """Angle between a body's z axis and the world vertical (knocked-over test)."""
    mujoco = load_mujoco()
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    return float(np.degrees(np.arccos(np.clip(mat[8], -1.0, 1.0))))
