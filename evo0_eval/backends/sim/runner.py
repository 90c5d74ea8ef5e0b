"""Run every pending trial of a campaign in simulation and store the outcomes (operator `sim`).

Workers only compute outcomes; the parent alone writes the database, one committed outcome
per trial, so a crash or Ctrl-C never leaves anything half stored. Seeds come from trial
identity (see `seeding`), which is why `--workers 2` reproduces `--workers 1` exactly.
"""

from __future__ import annotations

import multiprocessing as mp
import signal
import threading
import time
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from evo0_eval.backends.sim.bindings import ProbedPolicies, close_all, probe, resolve_bindings
from evo0_eval.backends.sim.episode import SimWorker, TrialResult, TrialSpec
from evo0_eval.backends.sim.identity import screened
from evo0_eval.backends.sim.job import VIDEO_MODES, PolicyOptions, SimJob  # noqa: F401 (re-export)
from evo0_eval.backends.sim.progress import progress_reporter
from evo0_eval.errors import UserError
from evo0_eval.service.identity import IdentityLedger

OPERATOR = "sim"
START_METHODS = ("fork", "spawn", "forkserver")
MAX_CONSECUTIVE_INVALID = 3  # this many invalid trials in a row, same reason: stop the run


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
    invalid_reasons: list[tuple[int, str]] = field(default_factory=list)  # (trial id, why)
    videos: list[str] = field(default_factory=list)
    stopping: list[str] = field(default_factory=list)  # sequential-stopping decisions made
    overshoot: int = 0  # trials stored after their cell stopped (they were in flight)
    stopped_reason: str = ""
    per_worker: dict[str, int] = field(default_factory=dict)  # --cluster: address -> trials


def run_sim_campaign(
    store,
    campaign_id: int,
    protocol,
    *,
    bindings: dict[str, str],
    workers: int = 1,
    video: str = "none",
    video_dir: Path = Path("reports/videos"),
    console=None,
    policy_options: dict | None = None,
    probed: dict[str, bool] | None = None,
    start_method: str | None = None,
    lease=None,
    max_consecutive_invalid: int = MAX_CONSECUTIVE_INVALID,
    cluster: str | None = None,
    record: bool = False,
    record_dir: Path = Path("reports/episodes"),
) -> SimSummary:
    """Play every pending trial of `campaign_id`; bindings from the command line win over the
    protocol's `sim: policies:`. Returns counts; a first Ctrl-C stops after the current trial.
    `policy_options` go to `torch:` policies (factory, device, replan_steps), named on the
    command line only: a protocol file never decides which code is imported. `probed` is
    `probe_policies`' answer when the caller already built each policy once (its instances
    are reused by a serial run). The campaign's pinned protocol is what runs: `protocol` is
    only checked to be it. `start_method` picks the pool's (default fork where available).
    `lease` (the campaign's, from `campaign.run_campaign`) guards every write. `cluster`
    (`local`, `local:N` or `tcp://HOST:PORT`) plays the trials as Dask tasks instead.
    `max_consecutive_invalid` invalid trials in a row with the same reason stop the run
    (UserError, after storing them): a dead server or a broken policy does not burn the
    whole campaign into invalid trials and replacements."""
    from evo0_eval.backends.sim.gl import ensure_gl_backend
    from evo0_eval.store.writes import lookups

    _check_counts(workers, max_consecutive_invalid)
    method = _start_method(start_method)
    where = cluster_spec(cluster, workers)
    ensure_gl_backend()  # workers inherit it; before any mujoco import in this process
    with store.session() as s:
        job, pinned, sim = _job(
            lookups.get_campaign(s, campaign_id),
            protocol,
            bindings,
            policy_options,
            video,
            video_dir,
            (record, record_dir),
        )
        specs = [
            TrialSpec(t.id, t.seq, t.code, t.task, t.condition, t.level, t.initial_index, t.policy)
            for t in lookups.pending_trials(s, campaign_id)
        ]
    summary = SimSummary(campaign_id, job.binding_map)
    if not isinstance(probed, ProbedPolicies):
        probed = probe(job.binding_map, job.policy_options) if probed is None else probed
    summary.test_doubles = dict(probed)
    live = probed.take(job.binding_map) if isinstance(probed, ProbedPolicies) else {}
    if start_method is None and any(type(p).needs_images for p in live.values()):
        # The preflight rendered (EGL) and may have run torch here: neither survives a fork
        # (children hang on their first render or parallel op), so start workers fresh.
        method = "spawn"
    serial = where is None and (workers == 1 or len(specs) <= 1)
    worker = _sane_worker(job, pinned, sim, live, specs, serial)
    t0 = time.perf_counter()
    with _StopOnInterrupt() as stop, progress_reporter(console, len(specs), summary) as report:
        stop.on_request = report.stopping
        from evo0_eval.service.batch import BatchService, Watcher

        service = BatchService(
            store, campaign_id, OPERATOR, lease=lease, face="sim", protocol=pinned
        )
        watch = Watcher(service, report.say)
        todo = watch.wanted(specs)  # lazily drops trials a stopping decision skipped
        if serial:
            results = _serial(todo, worker, stop)
        else:
            close_all(live)  # a pool or each Dask worker builds its own, once per process
            results = _parallel(todo, job, where, min(workers, len(specs)), stop, method, summary)
        ledger = IdentityLedger(store, campaign_id, pinned, face=OPERATOR)
        results = screened(results, ledger, live, job.binding_map, specs, summary)
        _store_all(results, service, specs, summary, report, watch, max_consecutive_invalid)
        summary.interrupted = stop.requested
        summary.stopping, summary.overshoot = watch.lines, watch.overshoot
    summary.wall_s = round(time.perf_counter() - t0, 2)
    summary.remaining = service.pending()
    service.finish()
    report.finish(summary)
    if summary.stopped_reason:
        raise UserError(summary.stopped_reason, location=f"campaign {campaign_id}")
    return summary


def _sane_worker(
    job: SimJob, pinned, sim, live: dict, specs: list[TrialSpec], serial: bool
) -> SimWorker:
    """The serial run's worker, after the scoring sanity check of every scene it will play
    (`sanity.check_scenes`: a UserError before anything is stored). A pooled or clustered
    run checks here too, on envs it then releases (each worker builds its own)."""
    from evo0_eval.backends.sim.sanity import check_scenes

    worker = SimWorker.from_job(job, protocol=pinned, sim=sim, policies=live if serial else {})
    try:
        check_scenes(worker, specs)
    except BaseException:
        worker.close()  # and, serial, the policies it was lent
        if not serial:
            close_all(live)
        raise
    if not serial:
        worker.release_envs()
    return worker


def _parallel(todo, job: SimJob, where, workers: int, stop, method: str, summary: SimSummary):
    if where is not None:
        from evo0_eval.backends.sim.cluster import clustered

        return clustered(todo, job, where, stop, summary.per_worker)
    return _pooled(todo, job, workers, stop, method)


def _check_counts(workers: int, max_consecutive_invalid: int) -> None:
    if workers < 1:
        raise UserError("--workers must be at least 1", location="--workers")
    if max_consecutive_invalid < 1:
        raise UserError(
            "--max-consecutive-invalid must be at least 1", location="--max-consecutive-invalid"
        )


def _store_all(
    results,
    service,
    specs: list[TrialSpec],
    summary: SimSummary,
    report,
    watch,
    max_consecutive_invalid: int,
) -> None:
    """Store each result once, in the order it comes; a streak of like invalid trials ends
    the run (`summary.stopped_reason`), and closing the generator drops what is in flight."""
    by_id, stored = {t.trial_id: t for t in specs}, set()
    streak = _InvalidStreak(max_consecutive_invalid)
    try:
        for result in results:
            if result.trial_id in stored:  # a retried task answers once; guard anyway
                continue
            stored.add(result.trial_id)
            _store(service, result, summary)
            report.trial(result, by_id)
            watch.stored(by_id[result.trial_id])
            if streak.add(result):
                summary.stopped_reason = streak.message()
                break
    finally:
        if hasattr(results, "close"):
            results.close()  # a pool waits for its in-flight trials and drops them (pending)


class _InvalidStreak:
    """Per binding, counts its invalid trials in a row whose reasons agree once numbers are
    masked (a NaN action's values differ from trial to trial; the reason does not). Per
    binding, because trials of the policies interleave: a dead server's streak must not be
    broken by the other policy's valid trials."""

    def __init__(self, limit: int):
        self.limit, self.last = limit, ("", "", 0)
        self.streaks: dict[Any, Any] = {}

    def add(self, result: TrialResult) -> bool:
        import re

        if result.invalid is None:
            self.streaks.pop(result.binding, None)
            return False
        key = re.sub(r"[-+]?\d[\d.e+-]*|\[[^\]]*\]", "#", result.invalid)
        old_key, count = self.streaks.get(result.binding, (None, 0))
        count = count + 1 if key == old_key else 1
        self.streaks[result.binding] = (key, count)
        self.last = (result.binding, result.invalid, count)
        return count >= self.limit

    def message(self) -> str:
        binding, reason, count = self.last
        return (
            f"stopped after {count} consecutive invalid trials of {binding} ({reason}); "
            "fix the policy or server, then run again to resume"
        )


def _job(campaign, protocol, bindings, policy_options, video, video_dir, record=(False, None)):
    """(job, pinned protocol, resolved sim): the one place the sim path resolves anything."""
    from evo0_eval.backends.sim.validate import resolve_sim
    from evo0_eval.protocol.loader import canonical_json, protocol_from_json

    if protocol is not None and canonical_json(protocol) != campaign.protocol_json:
        raise UserError(
            f"campaign {campaign.id} was created from another version of this "
            "protocol; run it with the protocol it pinned (or start one with --new)"
        )
    pinned = protocol_from_json(campaign.protocol_json)
    sim = resolve_sim(pinned)  # ProtocolErrors before anything runs
    job = SimJob.for_campaign(
        campaign,
        resolve_bindings(pinned, bindings),
        policy_options,
        video,
        video_dir,
        _record(pinned, *record),
    )
    return job, pinned, sim


def _record(pinned, flag: bool, directory):
    """The episodes this run keeps: the pinned protocol's `record:` block, or `--record`."""
    from evo0_eval.backends.sim.render import CAMERAS
    from evo0_eval.episodes import record_settings
    from evo0_eval.episodes.settings import DEFAULT_DIRECTORY

    return record_settings(pinned, flag, CAMERAS, str(directory or DEFAULT_DIRECTORY))


def cluster_spec(cluster: str | None, workers: int):
    if cluster is None:
        return None
    from evo0_eval.backends.sim.cluster import ClusterSpec

    if workers != 1:
        raise UserError(
            "give --cluster or --workers, not both (a cluster sizes itself)", location="--workers"
        )
    return ClusterSpec.parse(cluster)


def _start_method(name: str | None) -> str:
    available = mp.get_all_start_methods()
    if name is None:
        return "fork" if "fork" in available else "spawn"
    if name not in available:
        raise UserError(
            f"start method {name!r} is not available here; available: {', '.join(available)}"
        )
    return name


def _serial(specs, worker: SimWorker, stop):
    try:
        for spec in specs:
            if stop.requested:
                return
            yield worker.run(spec)
    finally:
        worker.close()


_WORKER: SimWorker | None = None


def _init_worker(job: SimJob) -> None:
    """Pool initializer: the job arrives as it was built in the parent; one worker per process."""
    global _WORKER
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent decides when to stop
    _WORKER = SimWorker.from_job(job)


def _work(spec: TrialSpec) -> TrialResult:
    return _WORKER.run(spec)  # type: ignore[union-attr]  # set by the pool's initializer


def _pooled(specs, job: SimJob, workers: int, stop, method: str):
    """Results in submission order, exactly as a serial run stores them (a replacement trial's
    seq and code depend on the order invalid trials are stored). At most two trials per
    worker are outstanding, so a stop request waits for little and a slow trial holds back
    only a few finished ones."""
    with ProcessPoolExecutor(
        workers, mp_context=mp.get_context(method), initializer=_init_worker, initargs=(job,)
    ) as pool:
        queue, inflight, ready = iter(specs), set(), {}
        order: deque[Any] = deque()
        while True:
            while not stop.requested and len(order) < 2 * workers:
                spec = next(queue, None)
                if spec is None:
                    break
                inflight.add(pool.submit(_work, spec))
                order.append(spec.trial_id)
            if not inflight:
                return
            done, inflight = wait(inflight, return_when=FIRST_COMPLETED)
            for fut in done:
                result = fut.result()
                ready[result.trial_id] = result
            while order and order[0] in ready:
                yield ready.pop(order.popleft())


def _store(service, result: TrialResult, summary: SimSummary) -> None:
    """One worker's result through the service (service.batch.BatchService.store_result)."""
    why = result.invalid
    stored = service.store_result(
        result.trial_id,
        result.outcome,
        invalid=None if why is None else f"{why} [{result.binding}]",
        started=result.started_at,
        ended=result.ended_at,
        binding=result.binding,
        artifact=result.artifact,
    )
    if stored == "invalid" and why is not None:
        summary.invalid += 1
        summary.invalid_reasons.append((result.trial_id, why))
    elif stored == "done":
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
