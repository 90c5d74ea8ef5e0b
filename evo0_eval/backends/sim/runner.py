"""Run every pending trial of a campaign in simulation and store the outcomes (operator `sim`).

Workers only compute outcomes; the parent alone writes the database, one committed outcome
per trial, so a crash or Ctrl-C never leaves anything half stored. Seeds come from trial
identity (see `seeding`), which is why `--workers 2` reproduces `--workers 1` exactly.
"""

from __future__ import annotations

import json
import sys
import multiprocessing as mp
import signal
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

from evo0_eval.backends.sim.episode import SimWorker, TrialResult, TrialSpec
from evo0_eval.backends.sim.progress import progress_reporter
from evo0_eval.backends.sim.validate import resolve_sim
from evo0_eval.errors import UserError

VIDEO_MODES = ("none", "failures", "all")
OPERATOR = "sim"


@dataclass
class SimSummary:
    campaign_id: int
    bindings: dict[str, str]
    test_doubles: dict[str, bool] = field(default_factory=dict)
    done: int = 0
    invalid: int = 0
    remaining: int = 0
    interrupted: bool = False
    wall_s: float = 0.0
    invalid_reasons: list[tuple[int, str]] = field(default_factory=list)
    videos: list[str] = field(default_factory=list)


def run_sim_campaign(store, campaign_id: int, protocol, *, bindings: dict[str, str],
                     workers: int = 1, video: str = "none",
                     video_dir: Path = Path("reports/videos"), console=None,
                     policy_options: dict | None = None,
                     probed: dict[str, bool] | None = None, lease=None) -> SimSummary:
    """Play every pending trial of `campaign_id`; bindings from the command line win over the
    protocol's `sim: policies:`. Returns counts; a first Ctrl-C stops after the current trial.
    `policy_options` go to `torch:` policies (factory, device, replan_steps), named on the
    command line only: a protocol file never decides which code is imported. `probed` is
    `probe_policies`' answer when the caller already built each policy once. `lease` (the
    campaign's, from `campaign.run_campaign`) guards every write."""
    from evo0_eval.store import repo

    if video not in VIDEO_MODES:
        raise UserError(f"--video must be one of {', '.join(VIDEO_MODES)}, not {video!r}")
    if workers < 1:
        raise UserError("--workers must be at least 1", location="--workers")
    resolve_sim(protocol)  # ProtocolErrors before anything runs
    binds = resolve_bindings(protocol, bindings)
    with store.session() as s:
        seed = repo.get_campaign(s, campaign_id).seed
        specs = [TrialSpec(t.id, t.seq, t.code, t.task, t.condition, t.level, t.initial_index,
                           t.policy) for t in repo.pending_trials(s, campaign_id)]
    summary = SimSummary(campaign_id, binds)
    opts = dict(policy_options or {})
    summary.test_doubles = probed if probed is not None else probe_policies(binds, opts)
    args = (json.dumps(protocol.model_dump(mode="json")), seed, binds, video, str(video_dir),
            campaign_id, opts)
    t0 = time.perf_counter()
    with _StopOnInterrupt() as stop, progress_reporter(console, len(specs), summary) as report:
        stop.on_request = report.stopping
        results = (_serial(specs, args, stop) if workers == 1 or len(specs) <= 1
                   else _pooled(specs, args, min(workers, len(specs)), stop))
        by_id = {t.trial_id: t for t in specs}
        for result in results:
            _store(store, result, summary, lease)
            report.trial(result, by_id)
        summary.interrupted = stop.requested
    summary.wall_s = round(time.perf_counter() - t0, 2)
    with store.session() as s:
        summary.remaining = repo.count_status(s, campaign_id, "pending")
        repo.mark_finished(s, repo.get_campaign(s, campaign_id), OPERATOR, lease=lease)
    report.finish(summary)
    return summary


def resolve_bindings(protocol, cli: dict[str, str]) -> dict[str, str]:
    """policy id -> URI for every protocol policy: command line first, then the sim block."""
    from evo0_eval.protocol.suggest import did_you_mean

    ids = protocol.policies.all
    for pid in cli:
        if pid not in ids:
            raise UserError(f"unknown policy {pid!r}{did_you_mean(pid, ids)}; protocol policies: "
                            f"{', '.join(ids)}", location=f"--policy {pid}")
    merged = {**((protocol.sim or {}).get("policies") or {}), **cli}
    missing = [p for p in ids if not merged.get(p)]
    if missing:
        raise UserError(f"no sim binding for policy {missing[0]!r}: pass --policy "
                        f"{missing[0]}=URI (e.g. scripted:oracle) or add it under sim: policies:",
                        location="--policy")
    return {p: merged[p] for p in ids}


def probe_policies(binds: dict[str, str], options: dict) -> dict[str, bool]:
    """Build (and, for servers, connect to) each policy once up front, so a bad URI, a bad
    checkpoint or a missing API key fails before trial 1; an unreachable server only warns,
    since its trials are marked invalid one by one."""
    from evo0_eval.policies.base import PolicyError
    from evo0_eval.policies.registry import make_policy, options_for

    out = {}
    for pid, uri in binds.items():
        policy = make_policy(uri, **options_for(uri, options))
        try:
            if hasattr(policy, "check"):
                policy.check()
        except PolicyError as exc:
            sys.stderr.write(f"warning: policy {pid} ({uri}): {exc}\n")
        finally:
            policy.close()
        out[pid] = policy.is_test_double
    return out


def _serial(specs, args, stop):
    worker = SimWorker(*_worker_args(args))
    try:
        for spec in specs:
            if stop.requested:
                return
            yield worker.run(spec)
    finally:
        worker.close()


_WORKER: SimWorker | None = None


def _worker_args(args):
    from evo0_eval.protocol.schema import Protocol

    text, seed, binds, video, video_dir, campaign_id, opts = args
    return (Protocol.model_validate(json.loads(text)), seed, binds, video, video_dir,
            campaign_id, opts)


def _init_worker(args) -> None:
    global _WORKER
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when to stop
    _WORKER = SimWorker(*_worker_args(args))


def _work(spec: TrialSpec) -> TrialResult:
    return _WORKER.run(spec)


def _pooled(specs, args, workers: int, stop):
    """At most two trials per worker in flight, so a stop request waits for little."""
    method = "fork" if "fork" in mp.get_all_start_methods() else "spawn"
    with ProcessPoolExecutor(workers, mp_context=mp.get_context(method),
                             initializer=_init_worker, initargs=(args,)) as pool:
        queue, inflight = iter(specs), set()
        while True:
            while not stop.requested and len(inflight) < 2 * workers:
                spec = next(queue, None)
                if spec is None:
                    break
                inflight.add(pool.submit(_work, spec))
            if not inflight:
                return
            done, inflight = wait(inflight, return_when=FIRST_COMPLETED)
            for fut in sorted(done, key=lambda f: f.result().seq):
                yield fut.result()


def _store(store, result: TrialResult, summary: SimSummary, lease=None) -> None:
    from evo0_eval.store import repo

    with store.session() as s:
        trial = repo.get_trial(s, result.trial_id)
        if result.invalid is not None:
            repo.invalidate(s, trial, f"{result.invalid} [{result.binding}]", OPERATOR,
                            lease=lease)
            summary.invalid += 1
            summary.invalid_reasons.append((result.seq, result.invalid))
            return
        repo.record_outcome(s, trial, result.outcome, OPERATOR, result.started_at,
                            result.ended_at, binding=result.binding, artifact=result.artifact,
                            lease=lease)
        summary.done += 1
        if result.artifact:
            summary.videos.append(result.artifact)


class _StopOnInterrupt:
    """First Ctrl-C: finish the current trial, store it, stop. Second: abort at once."""

    def __init__(self):
        self.requested = False
        self.on_request = lambda: None
        self._old = None

    def _handler(self, signum, frame):
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True
        self.on_request()

    def __enter__(self):
        if threading.current_thread() is threading.main_thread():
            self._old = signal.signal(signal.SIGINT, self._handler)
        return self

    def __exit__(self, *exc):
        if self._old is not None:
            signal.signal(signal.SIGINT, self._old)
        return False
