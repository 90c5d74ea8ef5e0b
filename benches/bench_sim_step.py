"""Sim env overhead, same scene, same run.

1. Env step vs a raw `mj_step` loop: the scripted oracle plays one can_frontal episode and its
   actions are recorded; `SimEnv.step` replays them, and the baseline replays the same
   control steps as plain Python `mj_step(m, d)` calls with the mocap set to the same
   setpoint. Goal: <= 1.15x.
2. Rendering base + wrist through `Cameras.render` vs a raw `mujoco.Renderer` on the same
   model, cameras and size. Goal: <= 1.1x.
Prints figures and ratios; asserts nothing.
"""

from __future__ import annotations

import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np

from evo0_eval.backends.sim import seeding
from evo0_eval.backends.sim.config import ProtocolSim
from evo0_eval.backends.sim.env import SimEnv
from evo0_eval.backends.sim.render import Cameras
from evo0_eval.backends.sim.scenes.can_frontal import FrontalSim
from evo0_eval.policies.scripted import PickPlaceDouble

REPEATS = int(os.environ.get("BENCH_REPEATS", "15"))
FRAMES = int(os.environ.get("BENCH_FRAMES", "400"))


def make_env() -> tuple[SimEnv, dict]:
    env = SimEnv(FrontalSim(), ProtocolSim())
    layout = env.task.sample(seeding.initial_rng(1, "can_frontal", 0))
    env.reset(layout, [], "put the can on the shelf")
    return env, layout


def record_actions(env, layout) -> tuple[list[np.ndarray], list[np.ndarray]]:
    policy = PickPlaceDouble("scripted:oracle")
    env.reset(layout, [], "x")
    actions, setpoints = [], []
    for _ in range(160):
        a = policy.act(env.observation({}, 1, privileged=True))
        env.step(a)
        actions.append(np.asarray(a, float))
        setpoints.append(env.data.mocap_pos[env.h.mocap].copy())
    return actions, setpoints


def time_env(env, layout, actions) -> float:
    env.reset(layout, [], "x")
    t = time.perf_counter()
    for a in actions:
        env.step(a)
    return time.perf_counter() - t


def time_raw(env, layout, actions, setpoints) -> float:
    env.reset(layout, [], "x")
    m, d, h = env.model, env.data, env.h
    n_sub = round(env.control_dt / m.opt.timestep)
    t = time.perf_counter()
    for a, pos in zip(actions, setpoints):
        d.mocap_pos[h.mocap] = pos
        d.ctrl[h.grip_act] = a[4] / 2
        for _ in range(n_sub):
            mujoco.mj_step(m, d)
    return time.perf_counter() - t


def bench_step() -> None:
    env, layout = make_env()
    actions, setpoints = record_actions(env, layout)
    env_ts, raw_ts = [], []
    for i in range(REPEATS):  # alternate, then take medians: machine load hits both alike
        if i % 2:
            env_ts.append(time_env(env, layout, actions))
        raw_ts.append(time_raw(env, layout, actions, setpoints))
        if not i % 2:
            env_ts.append(time_env(env, layout, actions))
    env_t, raw_t = float(np.median(env_ts)), float(np.median(raw_ts))
    n = len(actions) * round(env.control_dt / env.model.opt.timestep)
    print(
        f"env step:   {env_t / len(actions) * 1e6:8.1f} us/control step "
        f"({env_t / n * 1e6:.2f} us/physics step)"
    )
    print(
        f"raw mj_step:{raw_t / len(actions) * 1e6:8.1f} us/control step "
        f"({raw_t / n * 1e6:.2f} us/physics step)"
    )
    print(f"ratio env/raw: {env_t / raw_t:.3f}x (goal <= 1.15x)")


def bench_render(size=(224, 224)) -> None:
    env, _ = make_env()
    cams = Cameras(env.model)
    raw = mujoco.Renderer(env.model, *size)

    def ours():
        cams.render(env.data, size)

    def baseline():
        for cam in ("base", "wrist"):
            raw.update_scene(env.data, camera=cam)
            raw.render()

    for fn in (ours, baseline):  # warm up contexts and caches
        fn()
    times = {"env": [], "raw": []}
    block = 10
    for i in range(FRAMES // block):  # short alternating blocks: load drifts hit both alike
        order = (("env", ours), ("raw", baseline)) if i % 2 else (("raw", baseline), ("env", ours))
        for name, fn in order:
            t = time.perf_counter()
            for _ in range(block):
                fn()
            times[name].append((time.perf_counter() - t) / block)
    med = {k: float(np.median(v)) for k, v in times.items()}
    print(
        f"render base+wrist {size[0]}x{size[1]}: env {med['env'] * 1e3:.2f} ms, "
        f"raw {med['raw'] * 1e3:.2f} ms, ratio {med['env'] / med['raw']:.3f}x "
        f"(median of {len(times['env'])} alternating blocks; goal <= 1.1x)"
    )
    cams.close()
    raw.close()


if __name__ == "__main__":
    bench_step()
    try:
        bench_render()
    except Exception as exc:  # noqa: BLE001  no OpenGL here: say so, the step figures still stand
        print(f"render bench skipped: {exc}")
