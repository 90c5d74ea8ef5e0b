"""Steps/s of the Panda scene vs the gripper scene, same task, same run.

Three figures per embodiment (control steps at the protocol default 20 Hz, i.e. 25 physics
steps of 2 ms each):
  build   — seconds to compose and compile the task twin (the Panda's first compile in a
            process also builds its mesh collision hulls; later ones hit MuJoCo's cache);
  physics — `env.step` holding the start pose (contacts, servos, no policy);
  episode — the whole control loop of `episode.play` with the oracle double (for the Panda:
            forward kinematics + DLS IK in the Cartesian adapter every step).
BENCH_SCENE picks the scene (default can_shelf), BENCH_STEPS the physics step count,
BENCH_EPISODES the episode count.
"""

from __future__ import annotations

import os
import time

import numpy as np

from evo0_eval.backends.sim.gl import ensure_gl_backend

ensure_gl_backend()  # MUJOCO_GL before mujoco loads
from evo0_eval.backends.sim import config as C  # noqa: E402
from evo0_eval.backends.sim.env import SimEnv  # noqa: E402
from evo0_eval.backends.sim.episode import play  # noqa: E402
from evo0_eval.backends.sim.panda import PandaEnv, embodied_policy  # noqa: E402
from evo0_eval.backends.sim.scenes import SCENES  # noqa: E402
from evo0_eval.policies.registry import make_policy  # noqa: E402

SCENE = os.environ.get("BENCH_SCENE", "can_shelf")
STEPS = int(os.environ.get("BENCH_STEPS", "400"))
EPISODES = int(os.environ.get("BENCH_EPISODES", "4"))


def measure(env_cls, settings: C.ProtocolSim) -> dict:
    t0 = time.perf_counter()
    env = env_cls(SCENES.get(SCENE).config_model(), settings)
    build = time.perf_counter() - t0
    env.reset(env.task.sample(np.random.default_rng(0)), [], "bench")
    hold = env.state().astype(float)
    t0 = time.perf_counter()
    for _ in range(STEPS):
        env.step(hold)
    physics = STEPS / (time.perf_counter() - t0)
    policy = embodied_policy(make_policy("scripted:oracle"), env)
    steps, wall, wins = 0, 0.0, 0
    for i in range(EPISODES):
        env.reset(env.task.sample(np.random.default_rng(100 + i)), [], "bench")
        policy.reset(SCENE, "bench")
        t0 = time.perf_counter()
        info = play(env, policy, i, env.task.params.time_limit_s, None)
        wall += time.perf_counter() - t0
        steps += info["steps"]
        wins += bool(env.task.checks(env, info["memo"])[0]["success"])
    return {
        "build_s": build,
        "physics": physics,
        "episode": steps / wall,
        "success": f"{wins}/{EPISODES}",
        "ngeom": env.model.ngeom,
        "nv": env.model.nv,
    }


def main() -> None:
    panda = C.ProtocolSim(embodiment="panda")
    rows = {"gripper": measure(SimEnv, C.ProtocolSim()), "panda": measure(PandaEnv, panda)}
    print(
        f"scene {SCENE}: {STEPS} held steps, {EPISODES} oracle episodes per embodiment "
        f"(control steps/s at 20 Hz control, 2 ms physics)"
    )
    print(
        f"{'embodiment':<10} {'build s':>8} {'physics st/s':>13} {'episode st/s':>13} "
        f"{'oracle':>7} {'ngeom':>6} {'nv':>4}"
    )
    for name, r in rows.items():
        print(
            f"{name:<10} {r['build_s']:>8.2f} {r['physics']:>13.0f} {r['episode']:>13.0f} "
            f"{r['success']:>7} {r['ngeom']:>6} {r['nv']:>4}"
        )
    g, p = rows["gripper"], rows["panda"]
    print(
        f"gripper/panda ratio: physics {g['physics'] / p['physics']:.2f}x, "
        f"episode {g['episode'] / p['episode']:.2f}x"
    )


if __name__ == "__main__":
    main()
