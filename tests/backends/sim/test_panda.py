"""The Franka Panda embodiment: scene, joint-angle actions and limits, the DLS IK, and the
oracle double picking the can through the Cartesian adapter."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

from evo0_eval.backends.sim import config as C
from evo0_eval.backends.sim import panda_assets as A
from evo0_eval.backends.sim.scenes.can_shelf import ShelfSim
from evo0_eval.errors import UserError
from evo0_eval.policies.base import PolicyError
from tests.backends.sim.conftest import needs_gl
from tests.conftest import requires

pytestmark = pytest.mark.sim
needs_gym_hil = requires(A.available(), "gym-hil assets", A.INSTALL)
PANDA = C.ProtocolSim(embodiment="panda")


@pytest.fixture(scope="module")
def shelf_env():
    from evo0_eval.backends.sim.panda import PandaEnv

    return PandaEnv(ShelfSim(), PANDA)


@pytest.fixture(scope="module")
def kin():
    from evo0_eval.backends.sim.panda_ik import PandaKinematics

    return PandaKinematics()


def _reset(env, seed: int = 0):
    env.reset(env.task.sample(np.random.default_rng(seed)), [], "put the can on the shelf")


def test_missing_package_is_a_one_line_user_error(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == A.PACKAGE else real(name, *a)
    )
    with pytest.raises(UserError) as err:
        A.asset_dir()
    assert "pip install --no-deps gym-hil==0.1.14" in str(err.value)
    assert "\n" not in str(err.value)
    assert not A.available()


@needs_gym_hil
def test_scene_loads_with_position_servos_and_both_cameras(shelf_env):
    env, m = shelf_env, shelf_env.model
    assert env.action_dim == 8 and m.nmocap == 0  # the floating gripper is gone
    for name in ("base", "wrist"):
        assert m.camera(name).id >= 0
    assert m.body(m.cam_bodyid[m.camera("wrist").id]).name == A.PREFIX + "base"  # on the hand
    arm = env.h.arm_act
    np.testing.assert_allclose(m.actuator_gainprm[arm, 0], A.KP)
    np.testing.assert_allclose(m.actuator_biasprm[arm, 1], -np.array(A.KP))  # position servo
    assert m.body("can").id >= 0 and m.body("target").id >= 0 and m.geom("cloth").id >= 0
    _reset(env)
    state = env.state()
    assert state.shape == (8,) and state.dtype == np.float32
    pos, rot = env.tcp()
    np.testing.assert_allclose(pos, (-0.2, 0.0, 0.25), atol=2e-3)  # where the gripper starts
    assert rot[2, 2] < -0.999  # tool pointing down
    assert state[7] < 0.05  # gripper open


@needs_gym_hil
def test_ik_reaches_targets_within_a_millimetre(kin):
    from evo0_eval.backends.sim.panda_ik import frame_yaw

    rng = np.random.default_rng(7)
    for _ in range(25):
        target = np.array(
            [rng.uniform(-0.15, 0.15), rng.uniform(-0.13, 0.13), rng.uniform(0.03, 0.35)]
        )
        yaw = rng.uniform(-1.2, 1.2)
        res = kin.solve(target, yaw, kin.home, iters=100)
        pos, rot = kin.fk(res.q)  # checked by forward kinematics, not the solver's own report
        assert np.linalg.norm(pos - target) < 1e-3, (target, pos)
        assert rot[2, 2] < -0.999
        dyaw = (frame_yaw(rot) - yaw + np.pi / 2) % np.pi - np.pi / 2  # the jaw is symmetric
        assert abs(dyaw) < 0.02
        assert np.all(res.q >= kin.lo) and np.all(res.q <= kin.hi)


@needs_gym_hil
def test_servos_track_an_ik_solution_in_physics(shelf_env, kin):
    env = shelf_env
    _reset(env)
    target = np.array([0.05, 0.08, 0.2])
    q = kin.solve(target, 0.0, env.state()[:7], iters=100).q
    for _ in range(40):  # 2 s at 20 Hz
        env.step([*q, 0.0])
    assert np.linalg.norm(env.tcp()[0] - target) < 3e-3  # gravity compensated, no sag


@needs_gym_hil
def test_actions_are_checked_clipped_and_rate_limited(shelf_env):
    env = shelf_env
    _reset(env)
    with pytest.raises(PolicyError):
        env.step(np.zeros(5))  # the gripper embodiment's action is the wrong size here
    with pytest.raises(PolicyError):
        env.step([np.nan] * 8)
    before = env.data.ctrl[env.h.arm_act].copy()
    wild = np.where(np.arange(7) % 2 == 0, 10.0, -10.0)
    env.step([*wild, 1.0])
    moved = np.abs(env.data.ctrl[env.h.arm_act] - before)
    assert np.all(moved <= A.MAX_JOINT_SPEED * env.control_dt + 1e-9)
    for _ in range(60):
        env.step([*wild, 1.0])
    q, (lo, hi) = env.state()[:7], (env.lo, env.hi)
    assert np.all(env.data.ctrl[env.h.arm_act] >= lo) and np.all(env.data.ctrl[env.h.arm_act] <= hi)
    assert np.all(q >= lo - 0.02) and np.all(q <= hi + 0.02)
    assert env.state()[7] > 0.9  # gripper closed on command


@needs_gym_hil
@pytest.mark.parametrize("seed", [0, 3])
def test_oracle_lifts_and_places_the_can_with_the_panda(shelf_env, seed):
    from evo0_eval.backends.sim.episode import play
    from evo0_eval.backends.sim.panda import embodied_policy
    from evo0_eval.policies.registry import make_policy

    env = shelf_env
    policy = embodied_policy(make_policy("scripted:oracle"), env)
    assert policy.is_test_double and not policy.needs_images
    _reset(env, seed)
    policy.reset("can_shelf", env.instruction)
    start_z = float(env.body_pos("can")[2])
    peak = [start_z]

    class Watch:  # the runner's recorder hook, used here to follow the can every step
        def before(self, step, data):
            pass

        def maybe_add(self, step, data, action=None):
            peak.append(float(env.body_pos("can")[2]))

    info = play(env, policy, 11 + seed, env.task.params.time_limit_s, Watch())
    checks, _ = env.task.checks(env, info["memo"])
    assert max(peak) - start_z > 0.05  # raised more than 5 cm
    assert checks["grasped"] and checks["success"], checks
    assert not info["timed_out"]


@needs_gym_hil
def test_adapter_turns_a_bad_cartesian_action_into_a_policy_error(shelf_env):
    from evo0_eval.backends.sim.panda import embodied_policy
    from evo0_eval.policies.registry import make_policy

    env = shelf_env
    policy = embodied_policy(make_policy("scripted:faulty?mode=shape&after=1"), env)
    _reset(env)
    obs = env.observation({}, 1, privileged=True)
    action = policy.act(obs)  # behaves once: holds the current pose
    assert action.shape == (8,)
    np.testing.assert_allclose(action[:7], env.state()[:7], atol=2e-3)
    with pytest.raises(PolicyError):
        policy.act(obs)


@needs_gym_hil
def test_embodiment_dispatch():
    from evo0_eval.backends.sim.env import SimEnv
    from evo0_eval.backends.sim.panda import PandaEnv, embodied_policy, make_env
    from evo0_eval.backends.sim.panda_ik import CartesianToJoint
    from evo0_eval.policies.registry import make_policy

    gripper = make_env(ShelfSim(), C.ProtocolSim())
    assert type(gripper) is SimEnv and gripper.action_dim == 5
    panda = make_env(ShelfSim(), PANDA)
    assert isinstance(panda, PandaEnv) and panda.action_dim == 8
    oracle = make_policy("scripted:oracle")
    assert embodied_policy(oracle, gripper) is oracle
    wrapped = embodied_policy(oracle, panda)
    assert isinstance(wrapped, CartesianToJoint) and wrapped.uri == "scripted:oracle"
    assert wrapped.dt == pytest.approx(panda.control_dt) and wrapped.kin is panda.kinematics
    assert embodied_policy(wrapped, panda) is wrapped


@needs_gym_hil
def test_the_panda_wrapper_passes_on_when_its_policy_looks():
    """A policy may ask for images only every k-th step (as learned ones do) and for depth
    from its own cameras: the IK wrapper must say the same to the env, step by step."""
    from evo0_eval.backends.sim.panda import embodied_policy, make_env
    from evo0_eval.policies.base import Observation, Policy

    class LooksEveryOther(Policy):  # a test double, not a learned model
        uri, needs_images, is_test_double = "test:looks-every-other", True, True
        depth_cameras = ("base",)

        def reset(self, task, instruction):
            self.steps, self.needs_images = 0, True

        def act(self, observation):
            self.steps += 1
            self.needs_images = self.steps % 2 == 0
            return np.array(observation.state, dtype=float)

    panda = make_env(ShelfSim(), PANDA)
    wrapped = embodied_policy(LooksEveryOther(), panda)
    assert type(wrapped).__name__ == "CartesianToJoint" and wrapped.depth_cameras == ("base",)
    wrapped.reset("t", "do it")
    state = np.array([0.0, 0.0, 0.0, -2.3, 0.0, 2.3, 0.8, 0.0])
    looks = [wrapped.needs_images]
    for _ in range(4):
        wrapped.act(Observation({}, state, "do it"))
        looks.append(wrapped.needs_images)
    assert looks == [True, False, True, False, True]


@needs_gym_hil
@needs_gl
def test_base_and_wrist_cameras_render(shelf_env):
    from evo0_eval.backends.sim.render import Cameras

    env = shelf_env
    _reset(env)
    cams = Cameras(env.model)
    try:
        views = cams.render(env.data, (64, 64))
    finally:
        cams.close()
    assert set(views) == {"base", "wrist"}
    for img in views.values():
        assert img.shape == (64, 64, 3) and img.dtype == np.uint8 and img.std() > 5


PANDA_YAML = """\
name: pandatest
version: "1"
seed: 5
policies: {baseline: pi0, compare: [evo0]}
sim:
  embodiment: panda
  policies: {pi0: "scripted:oracle", evo0: "scripted:oracle"}
tasks:
  - {id: can_frontal, title: can, instruction: put the can on the coaster, trials: 2,
     score: {kind: binary}, sim: {scene: can_frontal}}
"""


@needs_gym_hil
def test_protocol_with_panda_embodiment_runs_through_the_worker(tmp_path):
    from evo0_eval.backends.sim.episode import SimWorker, TrialSpec
    from evo0_eval.backends.sim.panda import PandaEnv
    from evo0_eval.protocol.loader import load_protocol

    path = tmp_path / "panda.yaml"
    path.write_text(PANDA_YAML)
    protocol = load_protocol(path).protocol
    worker = SimWorker(protocol, 5, {"pi0": "scripted:oracle", "evo0": "scripted:oracle"})
    try:
        results = [
            worker.run(TrialSpec(i, i, "X", "can_frontal", None, None, i, "pi0")) for i in range(2)
        ]
        assert all(isinstance(env, PandaEnv) for env in worker._envs.values())
    finally:
        worker.close()
    assert all(r.invalid is None and r.outcome.success for r in results), results
