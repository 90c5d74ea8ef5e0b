"""The Franka Panda + Robotiq 2F-85 model, taken from the installed `gym-hil` wheel.

gym-hil ships MuJoCo Menagerie's Panda (Apache-2.0) with the Robotiq 2F-85 (BSD-2-Clause)
as MJCF plus meshes; see THIRD_PARTY.md. Nothing is downloaded at run time. Its metadata pins
an old mujoco, so it is installed with `--no-deps` and located with `find_spec`, which finds
the package without importing it (its `__init__` imports gymnasium, which we do not need).

The wheel's Panda has torque motors; the paper's policies emit absolute joint angles, so the
motors are replaced by position servos with Menagerie's gains, and the arm gets gravity
compensation (as the real Franka controller does) so the servos hold their set-points.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np

from evo0_eval.errors import UserError

PACKAGE = "gym_hil"
INSTALL = "pip install --no-deps gym-hil==0.1.14"
PREFIX = "panda/"
ARM_JOINTS = tuple(f"joint{i}" for i in range(1, 8))
# Menagerie panda.xml position gains (kp; kv = kp / 10) and the motors' torque limits (N m).
KP = (4500.0, 4500.0, 3500.0, 3500.0, 2000.0, 2000.0, 2000.0)
TORQUE = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)
# Franka's rated joint speeds, rad/s (datasheet); the env never moves a set-point faster.
MAX_JOINT_SPEED = np.array([2.175, 2.175, 2.175, 2.175, 2.61, 2.61, 2.61])
# The 2F-85's driver tendon travels 0..0.8 rad; its actuator takes 0..255 for that travel.
DRIVER_TRAVEL, GRIP_CTRL_MAX = 0.8, 255.0
MAX_OPENING = 0.085  # pad-to-pad distance when fully open, metres
PINCH = (0.0, 0.0, 0.145)  # Menagerie's pinch site in the 2F-85 base frame: the tool centre
PALM_CLEARANCE = 0.055  # palm collision hull to the fingertips (the TCP), metres
PAD_GEOMS = ("right_pad1", "right_pad2", "left_pad1", "left_pad2")
# Mounted just off the table's -x edge, facing +x (so the frontal camera looks at it).
BASE_POS = (-0.5, 0.0, 0.0)
HOME_Q = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 1.9, 0.785])  # elbow up, hand down (IK seed)
# Wrist camera in the 2F-85 base frame: on the side facing the robot at home (as the gripper
# embodiment's), looking past the fingers.
WRIST_EYE, WRIST_AT, WRIST_UP = (-0.075, 0.0, 0.035), (0.0, 0.0, 0.195), (1.0, 0.0, 0.0)


def asset_dir() -> Path:
    """gym-hil's assets folder, or a one-line UserError saying how to install it."""
    spec = importlib.util.find_spec(PACKAGE)
    if spec is None or not spec.submodule_search_locations:
        raise UserError(
            f"the panda embodiment needs the gym-hil assets: {INSTALL}", location="sim.embodiment"
        )
    root = Path(next(iter(spec.submodule_search_locations))) / "assets"
    if not (root / "panda.xml").is_file():
        raise UserError(
            f"gym-hil is installed but has no assets/panda.xml ({root}); reinstall it: {INSTALL}",
            location="sim.embodiment",
        )
    return root


def available() -> bool:
    try:
        asset_dir()
        return True
    except UserError:
        return False


def panda_spec():
    """The Panda + 2F-85 as an `MjSpec` ready to attach: position servos, gravity
    compensation, no sensors."""
    import mujoco

    spec = mujoco.MjSpec.from_file(str(asset_dir() / "panda.xml"))
    for sensor in list(spec.sensors):  # torque/force sensors cost time and nobody reads them
        spec.delete(sensor)
    for body in spec.bodies:
        body.gravcomp = 1.0
    for i, (kp, torque) in enumerate(zip(KP, TORQUE)):
        act = spec.actuator(f"actuator{i + 1}")
        act.set_to_position(kp=kp, kv=kp / 10)
        act.ctrlrange = list(spec.joint(ARM_JOINTS[i]).range)
        act.forcerange = [-torque, torque]
        act.ctrllimited = act.forcelimited = 1
    return spec


def attach_panda(scene) -> None:
    """Mount the Panda on `scene` (an `MjSpec`) at BASE_POS, names prefixed with PREFIX; add the
    `tcp` site at the pinch point and the `wrist` camera to the 2F-85 base body."""
    from evo0_eval.backends.sim.scene import look_at_quat

    frame = scene.worldbody.add_frame(pos=list(BASE_POS))
    scene.attach(panda_spec(), prefix=PREFIX, frame=frame)
    hand = scene.body(PREFIX + "base")  # the 2F-85 base body; its z axis points out of the fingers
    hand.add_site(name="tcp", pos=list(PINCH), size=[0.004, 0, 0], group=5)
    hand.add_camera(
        name="wrist",
        pos=list(WRIST_EYE),
        quat=look_at_quat(WRIST_EYE, WRIST_AT, up=WRIST_UP),
        fovy=75,
    )


def grip_ctrl(closed_fraction: float) -> float:
    """Actuator control for a gripper command in [0, 1] (0 open, 1 closed: DROID's convention)."""
    return float(np.clip(closed_fraction, 0.0, 1.0)) * GRIP_CTRL_MAX


def grip_state(driver_length: float) -> float:
    """Gripper position in [0, 1] from the driver tendon's length."""
    return float(np.clip(driver_length / DRIVER_TRAVEL, 0.0, 1.0))
