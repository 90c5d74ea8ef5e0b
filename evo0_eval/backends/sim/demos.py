"""Record demonstrations of a policy (by default the oracle, `scripted:oracle`) in the twins.

One compressed `.npz` per episode (numpy's own format: no extra dependency, loads lazily per
key) plus `meta.json` describing the run. The control loop is `episode.play` itself — the
recorder is a policy wrapper that renders and stores what the wrapped policy is shown and
what it answers — so demos see exactly the dynamics, idle stop and time limit of a trial.

Per episode (`episode_00000.npz`), T control steps, H×W images:

| key | dtype, shape | meaning |
|---|---|---|
| `base_rgb`, `wrist_rgb` | uint8 (T,H,W,3) | the cameras before each action |
| `base_depth`, `wrist_depth` | float16 (T,H,W) | metric depth along the camera axis (m) |
| `state` | float32 (T,5) | [x, y, z, yaw, opening] |
| `action` | float32 (T,5) | the absolute action sent: [tcp_x, tcp_y, tcp_z, yaw, opening_m] |
| `object_pos`, `object_quat` | float32 (T,K,3), (T,K,4) | free objects, order in `objects` |
| `objects` | str (K,) | object names |
| `labels` | float32 (7,) | at step 0: pick x, y, z, grasp_z, place x, y, z (place = pick + lift if none) |
| `base_fovy_deg`, `base_cam_pos`, `base_cam_xmat` | float32 | base camera intrinsics (vertical fov) and pose |
| `seed`, `initial_index`, `episode_seed` | int64 | campaign seed, layout index, seed handed to policies |
| `success` | bool | the scene's own success check at the end |
| `task`, `condition`, `level`, `instruction` | str | the cell and its instruction |
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, cast

import numpy as np

from evo0_eval.errors import UserError
from evo0_eval.policies.base import Observation, Policy
from evo0_eval.policies.learned.labels import LABELS

FORMAT = "evo0-demos/1"


def labels_of(priv: dict) -> np.ndarray:
    """What a perception model must predict at step 0, from the privileged poses."""
    pick = np.asarray(priv["pick"]["pos"], float)
    place = priv.get("place")
    goal = (
        np.asarray(place["pos"], float)
        if place is not None
        else pick + (0.0, 0.0, float(priv.get("lift_m", 0.1)))
    )
    return np.array([*pick, float(priv["pick"]["grasp_z"]), *goal], dtype=np.float32)


class _Recorder(Policy):
    """Wraps the demonstrator: records each observation (plus depth) and the action it gives."""

    needs_images = True
    is_test_double = True  # it hands privileged poses to the wrapped oracle

    def __init__(self, inner: Policy, env, size: tuple[int, int]):
        self.inner, self.env, self.size, self.uri = inner, env, size, inner.uri
        self.rows: dict[str, list] = {
            k: []
            for k in (
                "base_rgb",
                "wrist_rgb",
                "base_depth",
                "wrist_depth",
                "state",
                "action",
                "object_pos",
                "object_quat",
            )
        }
        self.first_priv: dict | None = None

    def reset(self, task: str, instruction: str) -> None:
        self.inner.reset(task, instruction)

    def act(self, observation: Observation) -> np.ndarray:
        depth = self.env.cameras.depth(self.env.data, self.size)
        names = [n for n in self.env.task.objects if n in self.env.layout]
        if self.first_priv is None:
            self.first_priv = observation.privileged
        action = np.asarray(self.inner.act(observation), dtype=np.float32)
        r = self.rows
        r["base_rgb"].append(observation.images["base"])
        r["wrist_rgb"].append(observation.images["wrist"])
        r["base_depth"].append(depth["base"].astype(np.float16))
        r["wrist_depth"].append(depth["wrist"].astype(np.float16))
        r["state"].append(np.asarray(observation.state, np.float32))
        r["action"].append(action)
        r["object_pos"].append(np.array([self.env.body_pos(n) for n in names], np.float32))
        r["object_quat"].append(np.array([self.env.body_quat(n) for n in names], np.float32))
        return action


@dataclass
class DemoSummary:
    out: str
    episodes: int = 0
    frames: int = 0
    successes: int = 0
    wall_s: float = 0.0
    files: list[str] = field(default_factory=list)

    @property
    def fps(self) -> float:
        return self.frames / self.wall_s if self.wall_s else 0.0


def record_demos(
    protocol,
    out: Path,
    *,
    episodes: int,
    seed: int,
    task: str | None = None,
    condition: str | None = None,
    level: str | None = None,
    image_size: tuple[int, int] = (64, 64),
    policy_uri: str = "scripted:oracle",
) -> DemoSummary:
    """Record `episodes` demos of one cell (default: the first task's base cell) with layouts
    from `seed`; pick a seed other than the evaluation campaign's so no test layout is seen."""
    from evo0_eval.backends.sim import seeding
    from evo0_eval.backends.sim.episode import SimWorker, TrialSpec, play
    from evo0_eval.policies.registry import make_policy

    if episodes < 1:
        raise UserError("--episodes must be at least 1", location="--episodes")
    task = task or protocol.tasks[0].id
    keys = [c.key for c in protocol.cells()]
    condition = (
        condition if condition is not None else next((c.id for c in protocol.conditions), None)
    )
    if level is None:  # a condition without levels has one, named like it
        level = next((k[2] for k in keys if k[:2] == (task, condition)), None)
    if (task, condition, level) not in keys:
        raise UserError(
            f"no cell {task}/{condition or '-'}/{level or '-'} in this protocol",
            location="--task/--condition/--level",
        )
    worker = SimWorker(protocol, seed, {p: policy_uri for p in protocol.policies.all})
    settings = worker.sim.protocol.model_copy(update={"image_size": list(image_size)})
    worker.sim = _with_settings(worker.sim, settings)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary, t0 = DemoSummary(str(out)), time.perf_counter()
    try:
        for i in range(episodes):
            spec = TrialSpec(0, 0, "", task, condition, level, i, protocol.policies.all[0])
            env, _cell = worker.prepare(spec)
            rec = _Recorder(make_policy(policy_uri), env, tuple(image_size))  # type: ignore[arg-type]  # (w, h)
            rec.reset(task, env.instruction)
            ep_seed = seeding.episode_seed(seed, task, i)
            info = play(env, rec, ep_seed, env.task.params.time_limit_s, None)
            checks, _metrics = env.task.checks(env, info["memo"])
            path = out / f"episode_{i:05d}.npz"
            _save(
                path,
                rec,
                env,
                dict(
                    seed=seed,
                    initial_index=i,
                    episode_seed=ep_seed,
                    success=bool(checks.get("success")),
                    task=task,
                    condition=condition or "",
                    level=level or "",
                ),
            )
            summary.episodes += 1
            summary.frames += len(rec.rows["state"])
            summary.successes += bool(checks.get("success"))
            summary.files.append(path.name)
    finally:
        worker.close()
    summary.wall_s = round(time.perf_counter() - t0, 3)
    meta = {
        "format": FORMAT,
        "protocol": protocol.name,
        "task": task,
        "condition": condition,
        "level": level,
        "seed": seed,
        "image_size": list(image_size),
        "policy": policy_uri,
        "control_hz": settings.control_hz,
        "labels": list(LABELS),
        **asdict(summary),
    }
    (out / "meta.json").write_text(json.dumps(meta, indent=2) + "\n")
    return summary


def _with_settings(sim, settings):
    from dataclasses import replace

    return replace(sim, protocol=settings)


def _save(path: Path, rec: _Recorder, env, ident: dict) -> None:
    cam = env.h.base_cam
    arrays: dict[str, Any] = {k: np.stack(v) for k, v in rec.rows.items()}
    first = cast("dict[str, Any]", rec.first_priv)  # a recorded episode has its first frame
    ids: dict[str, Any] = {k: np.array(v) for k, v in ident.items()}
    np.savez_compressed(
        path,
        **arrays,
        objects=np.array([n for n in env.task.objects if n in env.layout]),
        labels=labels_of(first),
        instruction=np.array(env.instruction),
        base_fovy_deg=np.float32(env.model.cam_fovy[cam]),
        base_cam_pos=np.asarray(first["camera"]["pos"], np.float32),
        base_cam_xmat=np.asarray(first["camera"]["xmat"], np.float32),
        **ids,
    )


def load_first_frames(directory: Path) -> dict[str, Any]:
    """Step-0 base RGB, depth and labels of every episode in a demo directory (what a
    perceive-then-act policy learns from), plus the camera's vertical field of view."""
    directory = Path(directory)
    files = sorted(directory.glob("episode_*.npz"))
    if not files:
        raise UserError(f"no episode_*.npz files in {directory}", location=str(directory))
    rgb, depth, labels, fovy = [], [], [], set()
    for f in files:
        with np.load(f) as z:
            rgb.append(z["base_rgb"][0])
            depth.append(z["base_depth"][0].astype(np.float32))
            labels.append(z["labels"])
            fovy.add(float(z["base_fovy_deg"]))
    if len(fovy) != 1:
        raise UserError(f"demos in {directory} mix camera fields of view {sorted(fovy)}")
    return {
        "rgb": np.stack(rgb),
        "depth": np.stack(depth),
        "labels": np.stack(labels),
        "fovy_deg": fovy.pop(),
    }
