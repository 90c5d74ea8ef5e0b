"""Scoring sanity, before trial 1 of every sim run: a scene whose checks already say success
at reset, or that a robot standing still succeeds, would score every policy alike (and a
do-nothing policy as perfect), so such a run stops with one line before anything is stored.

Once per scene (task) of the run: the first pending trial of each task is reset exactly as
it will be played (its layout, disturbance and seeds, on the env the run then reuses), its
checks are read before any step, and a hold-still policy plays it until the ordinary
resting rule ends it. A scene that passed is remembered for the life of the process under
a fingerprint of everything the answer depends on, so a resumed run does not ask again.
"""

from __future__ import annotations

import json
from collections.abc import Iterable

import numpy as np

from evo0_eval.backends.sim import seeding
from evo0_eval.backends.sim.episode import SimWorker, TrialSpec, play
from evo0_eval.errors import UserError
from evo0_eval.policies.base import Observation, Policy

_PASSED: set[str] = set()  # fingerprints of scenes that passed in this process


class HoldStill(Policy):
    """Stands still: answers every observation with the first state it saw (both
    embodiments' state is in their action space). Built in, not a binding: never stored."""

    uri = "builtin:hold-still"
    needs_images = False
    is_test_double = False  # no privileged poses; on the Panda no Cartesian IK wrapper

    def __init__(self) -> None:
        self._hold: np.ndarray | None = None

    def reset(self, task: str, instruction: str) -> None:
        self._hold = None

    def act(self, observation: Observation) -> np.ndarray:
        if self._hold is None:
            self._hold = np.asarray(observation.state, dtype=np.float64).copy()
        return self._hold


def check_scenes(worker: SimWorker, specs: Iterable[TrialSpec]) -> None:
    """UserError (one line naming the task and its scene) for the first scene of the run's
    pending trials that is successful at reset or lets a hold-still policy succeed."""
    first: dict[str, TrialSpec] = {}
    for spec in specs:
        first.setdefault(spec.task, spec)
    for task, spec in first.items():
        key = fingerprint(worker, spec)
        if key in _PASSED:
            continue
        problem = scene_problem(worker, spec)
        if problem:
            scene = worker.sim.tasks[task].scene
            raise UserError(
                f"scene {scene!r} fails the scoring sanity check: {problem}; "
                "its checks cannot tell a policy that works from one that does nothing "
                "(fix the scene's checks or its sim block); nothing was run",
                location=f"task {task}",
            )
        _PASSED.add(key)


def scene_problem(worker: SimWorker, spec: TrialSpec) -> str:
    """'' when the scene is sane for `spec`'s cell; else what went wrong, in words."""
    env, _cell = worker.prepare(spec)
    checks, _ = env.task.checks(env, env.task.start_tracking(env))
    if checks.get("success"):
        return "success is already true at reset, before the robot moved"
    policy = HoldStill()
    policy.reset(spec.task, env.instruction)
    stratum = seeding.stratum(worker.protocol, spec.condition, spec.level)
    seed = seeding.episode_seed(worker.seed, spec.task, spec.initial_index, stratum)
    info = play(env, policy, seed, env.task.params.time_limit_s, None)
    checks, _ = env.task.checks(env, info["memo"])
    if checks.get("success"):
        return f"a policy that holds still succeeds (after {info['sim_time_s']:g} s)"
    return ""


def fingerprint(worker: SimWorker, spec: TrialSpec) -> str:
    """Everything the answer depends on: the scene's and the run's sim settings, the
    disturbance, the seed and the initial condition the check was played from."""
    return json.dumps(
        [
            worker.sim.tasks[spec.task].model_dump(mode="json"),
            worker.sim.protocol.model_dump(mode="json"),
            worker.sim.disturbance(spec.condition, spec.level).model_dump(mode="json"),
            worker.seed,
            spec.task,
            spec.initial_index,
        ],
        sort_keys=True,
        default=str,
    )
