"""Sim trials as Dask tasks (`--cluster local[:N]` or `--cluster tcp://HOST:PORT`).

The cluster only computes outcomes; the client stores them, in submission order, exactly as
`--workers N` does, so outcomes equal a serial run's (they depend only on the campaign seed and
the trial's identity, see `seeding`). A worker lost mid-trial is Dask's to handle: the
scheduler re-runs the task elsewhere (up to `distributed.scheduler.allowed-failures` times)
and the client, which keeps one future per trial, stores each trial once. Each worker process
builds the job's policies and scenes once, in a module-level cache keyed by the job's digest.
Dask is imported only here, only when `--cluster` is given.
"""

from __future__ import annotations

import hashlib
import os
import signal
import threading
import time
from collections import deque
from contextlib import contextmanager
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from evo0_eval.errors import UserError

if TYPE_CHECKING:  # imported in the worker (it pulls in MuJoCo)
    from evo0_eval.backends.sim.episode import SimWorker

CONNECT_TIMEOUT_S = 20
NO_WORKERS_TIMEOUT_S = float(os.environ.get("EVO0_EVAL_NO_WORKERS_TIMEOUT_S", 120))
"""How long trials may wait on a cluster with no worker attached before the run stops
(their trials stay pending, so a rerun resumes them)."""
POLL_S = 2.0
_WORKERS: dict[str, SimWorker] = {}  # job digest -> SimWorker, per worker process


@dataclass(frozen=True)
class ClusterSpec:
    """`local` with `n` worker processes, or the `address` of a running scheduler."""

    address: str | None = None
    n: int = 0

    @classmethod
    def parse(cls, text: str) -> ClusterSpec:
        text = text.strip()
        if text == "local":
            return cls(n=max(1, os.cpu_count() or 1))
        if text.startswith("local:"):
            count = text.removeprefix("local:")
            if not count.isdigit() or int(count) < 1:
                raise UserError(
                    f"local:N needs a worker count of at least 1, not {count!r}",
                    location=f"--cluster {text}",
                )
            return cls(n=int(count))
        if text.startswith(("tcp://", "tls://")) and ":" in text.split("://", 1)[1]:
            return cls(address=text)
        raise UserError(
            "expected local, local:N or tcp://HOST:PORT (a dask scheduler)",
            location=f"--cluster {text}",
        )


def job_digest(job) -> str:
    """A stable key for the job: the same on every process, unlike `hash()` of a str."""
    return hashlib.sha256(repr(job).encode()).hexdigest()[:16]


def run_trial(job, digest: str, spec):
    """The Dask task: (result, worker address). Builds the worker once per process and job."""
    from distributed import get_worker

    from evo0_eval.backends.sim.episode import SimWorker
    from evo0_eval.backends.sim.gl import ensure_gl_backend

    worker = _WORKERS.get(digest)
    if worker is None:
        ensure_gl_backend()
        for old in _WORKERS.values():  # another campaign's: one job per process at a time
            old.close()
        _WORKERS.clear()
        worker = _WORKERS[digest] = SimWorker.from_job(job)
    return worker.run(spec), get_worker().address


@contextmanager
def _workers_ignore_ctrl_c():
    """A terminal's Ctrl-C goes to the whole process group: the local worker processes would
    die with it and leave their trials' futures waiting forever. Processes spawned while
    SIGINT is ignored inherit that (Python keeps an inherited SIG_IGN), so only this process
    hears the key and stops after the trials in flight, as `--workers N` does."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


class Cluster:
    """A client on `spec`'s cluster (started here for `local`), closed on exit."""

    def __init__(self, spec: ClusterSpec):
        self.spec = spec
        # distributed's Client and LocalCluster (imported in __enter__), set there
        self.client: Any = None
        self._local: Any = None

    def __enter__(self) -> Cluster:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise UserError(
                "--cluster needs Dask: pip install 'evo0-eval[dask]'", location="--cluster"
            ) from None
        if self.spec.address is None:
            with _workers_ignore_ctrl_c():
                self._local = LocalCluster(
                    n_workers=self.spec.n,
                    threads_per_worker=1,
                    processes=True,
                    dashboard_address=None,
                )
            self.client = Client(self._local)
            return self
        try:
            self.client = Client(self.spec.address, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError) as exc:
            raise UserError(
                f"cannot reach the Dask scheduler: {exc}", location=f"--cluster {self.spec.address}"
            ) from None
        return self

    def __exit__(self, *exc: object) -> Literal[False]:
        for closer in (self.client, self._local):
            if closer is not None:
                closer.close()
        return False

    def slots(self) -> int:
        """Threads across the workers now attached (at least 1, to keep submitting)."""
        info = self.client.scheduler_info().get("workers", {})
        return max(1, sum(w.get("nthreads", 1) for w in info.values()))


def clustered(specs, job, spec: ClusterSpec, stop, per_worker: dict[str, int]):
    """Results in submission order (a replacement trial's seq and code depend on the order
    invalid trials are stored). About two trials per worker thread are outstanding, so a stop
    request waits for little. One future per trial: a retried task still yields once.
    `per_worker` counts the trials each worker address finished (the summary's throughput)."""

    digest = job_digest(job)
    with Cluster(spec) as cluster:
        client = cluster.client
        queue, inflight, ready = iter(specs), {}, {}
        order: deque[Any] = deque()
        while True:
            limit = 2 * cluster.slots()
            while not stop.requested and len(order) < limit:
                trial = next(queue, None)
                if trial is None:
                    break
                fut = client.submit(
                    run_trial,
                    job,
                    digest,
                    trial,
                    pure=False,
                    key=f"sim-trial-{digest}-{trial.trial_id}-{time.time_ns()}",
                )
                inflight[fut.key] = (fut, trial)
                order.append(trial.trial_id)
            if not inflight:
                return
            for fut in _first_done(cluster, [f for f, _ in inflight.values()], spec):
                _, trial = inflight.pop(fut.key)
                result, address = _result(fut, trial)
                per_worker[address] = per_worker.get(address, 0) + 1
                ready[result.trial_id] = result
            while order and order[0] in ready:
                yield ready.pop(order.popleft())


def _first_done(cluster: Cluster, futures: list, spec: ClusterSpec):
    """The futures done next; a cluster that keeps no worker for NO_WORKERS_TIMEOUT_S stops
    the run with one line instead of waiting forever."""
    from distributed import wait

    since = None
    while True:
        try:
            return wait(futures, timeout=POLL_S, return_when="FIRST_COMPLETED").done
        except TimeoutError:
            pass
        if cluster.client.scheduler_info().get("workers"):
            since = None
            continue
        since = since or time.monotonic()
        if time.monotonic() - since >= NO_WORKERS_TIMEOUT_S:
            where = spec.address or "the local cluster"
            raise UserError(
                f"no Dask worker attached to {where} for "
                f"{NO_WORKERS_TIMEOUT_S:.0f} s; {len(futures)} trials in flight "
                "stay pending: start workers and run again to resume",
                location="--cluster",
            )


def _result(fut, trial):
    """The task's answer; a trial that killed every worker it ran on is one clear line."""
    from distributed import KilledWorker

    try:
        return fut.result()
    except KilledWorker:
        raise UserError(
            f"trial {trial.seq}: its Dask worker died each time it ran "
            "(distributed.scheduler.allowed-failures); see the worker logs"
        ) from None
