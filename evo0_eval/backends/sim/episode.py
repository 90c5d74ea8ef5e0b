"""Play one trial: build (or reuse) the twin, reset it from the trial's identity, loop
policy → env until the policy rests or time runs out, then score with the protocol's rules.

`SimWorker` holds everything a process needs and nothing about the database, so the same
code runs in the parent (`--workers 1`) and in pool processes.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np

from evo0_eval.backends.sim import seeding
from evo0_eval.backends.sim.execution import execution_extra
from evo0_eval.backends.sim.gl import ensure_gl_backend
from evo0_eval.backends.sim.job import PolicyOptions, SimJob
from evo0_eval.backends.sim.recording import Recorders
from evo0_eval.backends.sim.validate import resolve_sim
from evo0_eval.errors import UserError
from evo0_eval.policies.base import Policy, PolicyError
from evo0_eval.protocol.schema import CellKey
from evo0_eval.scoring import Outcome, describe_score, validate_outcome


@dataclass(frozen=True)
class TrialSpec:
    """The identity of a pending trial, detached from the ORM so it can cross processes."""

    trial_id: int
    seq: int
    code: str
    task: str
    condition: str | None
    level: str | None
    initial_index: int
    policy: str


@dataclass
class TrialResult:
    trial_id: int
    seq: int
    binding: str
    outcome: Outcome | None
    invalid: str | None
    started_at: datetime
    ended_at: datetime
    artifact: str | None = None
    label: str = ""  # what the progress line shows, e.g. "centering/-/- pi0: 4/5"
    identities: tuple = ()  # the policy server's fingerprints at connects during the trial


class PolicyCrash(Exception):
    """A policy's own exception (a bug in it, not in the sim): the trial becomes invalid."""


def _now() -> datetime:
    return datetime.now(UTC).replace(tzinfo=None)


class SimWorker:
    """One per process. `sim` (the resolved sim blocks) and `policies` (already built, e.g. by
    the parent's probe) may be handed in so that nothing is resolved or built twice; each
    policy is otherwise built on first use and kept until `close()`."""

    def __init__(
        self,
        protocol,
        campaign_seed: int,
        bindings: dict[str, str],
        video: str = "none",
        video_dir: Path | str = "reports/videos",
        campaign_id: int = 0,
        policy_options: dict | PolicyOptions | None = None,
        *,
        sim=None,
        policies: dict[str, Policy] | None = None,
        record=None,  # episodes.RecordSettings, or None: no episodes kept
    ):
        ensure_gl_backend()  # before env/render first import mujoco in this process
        self.protocol, self.seed, self.bindings = protocol, campaign_seed, dict(bindings)
        self.sim = sim if sim is not None else resolve_sim(protocol)
        self.video, self.video_dir, self.campaign_id = video, Path(video_dir), campaign_id
        self.record = record
        self._envs: dict = {}
        self._policies: dict[str, Policy] = dict(policies or {})
        self.policy_options = PolicyOptions.of(policy_options)

    @classmethod
    def from_job(
        cls, job: SimJob, *, protocol=None, sim=None, policies: dict[str, Policy] | None = None
    ) -> SimWorker:
        """A worker for `job`; the parent passes what it already parsed, resolved and built."""
        return cls(
            protocol if protocol is not None else job.protocol(),
            job.seed,
            job.binding_map,
            job.video.mode,
            job.video.directory,
            job.campaign_id,
            job.policy_options,
            sim=sim,
            policies=policies,
            record=job.record,
        )

    def env(self, task_id: str, flags: frozenset[str]):
        from evo0_eval.backends.sim.env import SimEnv
        from evo0_eval.backends.sim.render import Cameras

        key = (task_id, flags)
        if key not in self._envs:
            make: Callable[..., Any] = SimEnv
            if self.sim.protocol.embodiment == "panda":  # imported only when asked for
                from evo0_eval.backends.sim.panda import make_env as make
            env = make(self.sim.tasks[task_id], self.sim.protocol, flags)
            env.cameras = Cameras(env.model)
            self._envs[key] = env
        return self._envs[key]

    def policy(self, policy_id: str) -> Policy:
        if policy_id not in self._policies:
            from evo0_eval.policies.registry import make_policy

            uri = self.bindings[policy_id]
            self._policies[policy_id] = make_policy(uri, **self.policy_options.for_uri(uri))
        return self._policies[policy_id]

    def prepare(self, t: TrialSpec):
        """Reset the trial's twin from its identity alone: (env, cell), ready to play."""
        cell = self.protocol.cell(CellKey.of(t))
        disturbance = self.sim.disturbance(t.condition, t.level)
        env = self.env(t.task, disturbance.flags)
        stratum = seeding.stratum(self.protocol, t.condition, t.level)
        layout = env.task.sample(seeding.initial_rng(self.seed, t.task, t.initial_index, stratum))
        disturbance.apply_layout(
            layout,
            seeding.variation_rng(self.seed, t.task, t.condition, t.level, t.initial_index),
            env.task.view,
        )
        env.reset(layout, [disturbance], cell.instruction)
        return env, cell

    def run(self, t: TrialSpec) -> TrialResult:
        """Play `t`; the result carries the server fingerprints read during it (sim.identity)."""
        result = self._play(t)
        result.identities = tuple(getattr(self._policies.get(t.policy), "server_identities", ()))
        return result

    def _play(self, t: TrialSpec) -> TrialResult:
        started = _now()
        binding = self.bindings[t.policy]
        env, cell = self.prepare(t)
        policy = self.policy(t.policy)
        if self.sim.protocol.embodiment == "panda":
            from evo0_eval.backends.sim.panda import embodied_policy

            policy = embodied_policy(policy, env)  # Cartesian doubles go through the IK
        recorder = Recorders(self._recorder(env, t), self._episode(env, t, cell))
        try:
            policy.reset(t.task, env.instruction)
            info = play(
                env,
                policy,
                seeding.episode_seed(
                    self.seed,
                    t.task,
                    t.initial_index,
                    seeding.stratum(self.protocol, t.condition, t.level),
                ),
                env.task.params.time_limit_s,
                recorder or None,
            )
        except (PolicyError, PolicyCrash) as exc:  # the trial is void; the campaign goes on
            reason = str(exc) if isinstance(exc, PolicyCrash) else f"policy error: {exc}"
            self._finish_video(recorder.video, None, cell)
            if recorder.episode is not None:
                recorder.episode.discard()  # a void trial is run again; its episode is not one
            return TrialResult(t.trial_id, t.seq, binding, None, reason, started, _now())
        memo = info.pop("memo")
        checks, metrics = env.task.checks(env, memo)
        latency = execution_extra(info, policy)  # duration, calls, latency (sim.execution)
        outcome = to_outcome(
            cell,
            checks,
            {
                **metrics,
                **info,
                **latency,
                "policy_uri": binding,
                "test_double": policy.is_test_double,
            },
            self.protocol.failure_tags,
            env.task.failure_tags(env, memo, checks),
        )
        artifact = self._finish_video(recorder.video, outcome, cell)
        if recorder.episode is not None:
            kept = recorder.episode.keep()
            if artifact is None and kept is not None:  # the report links the episode's video
                artifact = str(kept / f"{recorder.episode.writer.cameras[0]}.mp4")
        return TrialResult(
            t.trial_id,
            t.seq,
            binding,
            outcome,
            None,
            started,
            _now(),
            artifact,
            describe_score(cell.score, outcome),
        )

    def first_action(self, t: TrialSpec) -> None:
        """One `act()` of `t.policy` on the real first observation of `t` (the run's
        preflight); raises PolicyError / PolicyCrash as a trial would."""
        env, _cell = self.prepare(t)
        policy = self.policy(t.policy)
        if self.sim.protocol.embodiment == "panda":
            from evo0_eval.backends.sim.panda import embodied_policy

            policy = embodied_policy(policy, env)
        policy.reset(t.task, env.instruction)
        act_once(
            env,
            policy,
            seeding.episode_seed(self.seed, t.task, t.initial_index),
            tuple(self.sim.protocol.image_size),  # type: ignore[arg-type]  # (w, h)
        )

    def release_envs(self) -> None:
        """Close the twins and renderers but keep the policies (they were lent)."""
        for env in self._envs.values():
            env.cameras.close()
        self._envs.clear()

    def _recorder(self, env, t: TrialSpec):
        from evo0_eval.backends.sim.render import VideoRecorder

        if self.video == "none":
            return None
        s = self.sim.protocol
        path = self.video_dir / f"c{self.campaign_id}_t{t.seq:04d}_{t.code}.mp4"
        return VideoRecorder(
            env.cameras,
            tuple(s.video_size),  # type: ignore[arg-type]  # (w, h)
            round(s.control_hz / s.video_fps),
            path,
            s.video_fps,
        )

    def _episode(self, env, t: TrialSpec, cell):
        if self.record is None:
            return None
        from evo0_eval.backends.sim.recording import SimEpisodeRecorder
        from evo0_eval.episodes import EpisodeMeta

        meta = EpisodeMeta(
            campaign=self.campaign_id,
            trial=t.trial_id,
            seq=t.seq,
            code=t.code,
            task=t.task,
            condition=t.condition,
            level=t.level,
            initial=t.initial_index,
            instruction=env.instruction,
            source="sim",
            policy=None if self.protocol.blinding else t.policy,  # revealed from the start
        )
        return SimEpisodeRecorder(env, self.record, self.sim.protocol.control_hz, meta)

    def _finish_video(self, recorder, outcome: Outcome | None, cell) -> str | None:
        if recorder is None:
            return None
        if outcome is None or (self.video == "failures" and full_marks(cell, outcome)):
            recorder.discard()
            return None
        return recorder.keep()

    def close(self) -> None:
        for p in self._policies.values():
            p.close()
        for env in self._envs.values():
            env.cameras.close()
        self._policies.clear()
        self._envs.clear()


def play(env, policy: Policy, episode_seed: int, time_limit: float, recorder) -> dict:
    """Run the control loop; the returned dict holds the task's tracking memo and timings."""
    settings = env.settings
    max_steps = max(1, math.ceil(time_limit / env.control_dt))
    idle_needed = max(1, math.ceil(settings.idle_stop_s / env.control_dt))
    size = tuple(settings.image_size)
    memo = env.task.start_tracking(env)
    prev, idle, step, t0 = None, 0, 0, time.perf_counter()
    act_ms: list[float] = []  # each act() call's time: the loop's policy calls
    for step in range(max_steps):
        if recorder is not None:
            recorder.before(step, env.data)  # the episode's row: what the policy is shown
        action = act_once(env, policy, episode_seed, size, act_ms)
        env.task.track(env, memo)
        if recorder is not None:
            recorder.maybe_add(step, env.data, action)
        idle = idle + 1 if prev is not None and np.array_equal(action, prev) and env.still() else 0
        if idle >= idle_needed:
            break
        prev = action
    return {
        "memo": memo,
        "act_ms": act_ms,
        "steps": step + 1,
        "sim_time_s": round(env.data.time, 3),
        "timed_out": idle < idle_needed,
        "wall_s": round(time.perf_counter() - t0, 3),
    }


def observe(env, policy: Policy, episode_seed: int, size: tuple[int, int]):
    """What `policy` is shown now: images only if it wants them (plus depth for the cameras
    in its `depth_cameras`, as `images["<cam>_depth"]`), true poses only for test doubles."""
    images = env.cameras.render(env.data, size) if policy.needs_images else {}
    if images and getattr(policy, "depth_cameras", ()):  # e.g. learned:vision-fused
        depth = env.cameras.depth(env.data, size, policy.depth_cameras)  # type: ignore[attr-defined]  # checked above
        images.update({f"{cam}_depth": d for cam, d in depth.items()})
    return env.observation(images, episode_seed, privileged=policy.is_test_double)


def act_once(
    env, policy: Policy, episode_seed: int, size: tuple[int, int], act_ms: list | None = None
) -> np.ndarray:
    """One observe → act → step; the checked action (PolicyError / PolicyCrash otherwise).
    `act_ms` gets the time `act()` took (the sim's per-call latency)."""
    obs = observe(env, policy, episode_seed, size)
    start = time.perf_counter()
    try:
        raw = policy.act(obs)
    except (PolicyError, UserError):
        raise  # UserError: a set-up mistake (e.g. a missing camera) stops the campaign
    except Exception as exc:
        raise PolicyCrash(f"policy raised {type(exc).__name__}: {exc}") from exc
    if act_ms is not None:
        act_ms.append((time.perf_counter() - start) * 1000.0)
    return env.step(raw)  # checks the action: PolicyError if malformed


# A protocol's own word for a sim tag wins (robustness.yaml says no_grasp, missed_target).
TAG_SYNONYMS = {"not_grasped": "no_grasp", "off_target": "missed_target"}


def to_outcome(
    cell, checks: dict, extra: dict, allowed_tags: list[str], scene_tags: Sequence[str] = ()
) -> Outcome:
    """Map the scene's checks onto the cell's score kind; tag the failure from the scene's
    own checks (`SceneTask.failure_tags`). Sim tags are accepted even when the protocol's
    `failure_tags` does not list them: the sim, not a person, names them."""
    from evo0_eval.protocol.sim_tags import SIM_TAGS

    spec = cell.score
    allowed_tags = [*allowed_tags, *SIM_TAGS]
    tags = [TAG_SYNONYMS[t] if TAG_SYNONYMS.get(t) in allowed_tags else t for t in scene_tags]
    if not checks.get("grasped", True) and "no_grasp" in allowed_tags and "no_grasp" not in tags:
        tags.append("no_grasp")
    detail = {
        "checks": {
            k: (bool(v) if not isinstance(v, int) or isinstance(v, bool) else v)
            for k, v in checks.items()
        },
        **extra,
    }
    out = spec.from_checks(checks, tags=tuple(tags), extra=detail)
    if extra.get("timed_out") and not full_marks(cell, out) and "timeout" in allowed_tags:
        out = Outcome(out.success, out.score, out.stages, (*out.tags, "timeout"), extra=detail)
    validate_outcome(spec, out, allowed_tags)
    return out


def full_marks(cell, outcome: Outcome) -> bool:
    return cell.score.full_marks(outcome)
