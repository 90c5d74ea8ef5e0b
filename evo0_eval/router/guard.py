"""The router's safety on one robot connection: every action chunk through the protocol's
`safety:` limits (`router/safety.py`) before the robot sees it, and the robot's stop.

- A stop in force (an `estop` event, from this router's own `on_violation: stop`, the
  console's Stop robot button, `POST /api/v1/estop` or `evo0-eval estop`, in any process:
  the connection's TrialWatch re-reads it whenever the campaign got a new event) means no
  observation is forwarded and the robot gets a hold chunk (its last executed step on every
  row, or zeros with `hold: zeros`), in the shape it has been getting, so openpi's
  ActionChunkBroker keeps slicing it; with nothing to hold yet, a text frame (openpi's client
  raises it, and the robot gets no action at all). The service records the stop and marks
  the trial invalid (`evo0_eval.service.safety`); only the operator's resume lifts it.
- Every chunk checked is counted per trial (chunks, clamped, held, each kind of violation)
  and stored as append-only `safety` events (`SafetyLog`); the stops are the `estop`
  events themselves. A policy that needed clamping is counted, never silently fixed.
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from evo0_eval.policies import wire
from evo0_eval.policies.base import PolicyError
from evo0_eval.protocol.safety import Safety
from evo0_eval.router.safety import Checked, Limiter
from evo0_eval.store.reads.safety import Stop
from evo0_eval.store.writes import safety_events

SAFETY_STOP = "safety stop: {}"


def read_actions(message: object) -> np.ndarray:
    """The reply's `actions` as the limits take them: any numeric array (NaN, inf and the
    shape are the limits' to judge, so the robot gets a hold, not a failed trial)."""
    if not isinstance(message, dict) or "actions" not in message:
        got = sorted(map(str, message)) if isinstance(message, dict) else type(message).__name__
        raise PolicyError(f"reply has no 'actions' (got {got})")
    actions = message["actions"]
    if not isinstance(actions, np.ndarray) or actions.dtype.kind not in "biuf":
        raise PolicyError("reply 'actions' is not a numeric array")
    return actions


@dataclass
class _Counts:
    chunks: int = 0
    clamped: int = 0
    held: int = 0
    violations: dict[str, int] = field(default_factory=dict)
    flushed: int = -1  # `chunks` at the last stored record

    def payload(self, trial_id: int) -> dict:
        return {
            "trial": trial_id,
            "chunks": self.chunks,
            "clamped": self.clamped,
            "held": self.held,
            "violations": dict(self.violations),
        }


class SafetyLog:
    """Per-trial safety counts of one router, shared by its connections (thread-safe).
    A record is stored at a trial's first clamp or hold, every `every` chunks, on a trial
    change and on close; a busy database is warned about and retried at the next flush."""

    def __init__(self, store, campaign_id: int, every: int = 50, warn=None):
        self.store, self.campaign_id, self.every = store, campaign_id, every
        self.trials: dict[int, _Counts] = {}
        self._lock = threading.Lock()
        self._warn = warn or (lambda text: print(f"evo0-eval route: {text}", file=sys.stderr))

    def count(self, trial_id: int, checked: Checked) -> bool:
        """Count one checked chunk; True when the trial's record is due to be stored."""
        with self._lock:
            rec = self.trials.setdefault(trial_id, _Counts())
            rec.chunks += 1
            first = checked.action != "pass" and rec.clamped + rec.held == 0
            rec.clamped += checked.action == "clamp"
            rec.held += checked.action in ("hold", "stop")
            for kind in {v.kind for v in checked.violations}:
                rec.violations[kind] = rec.violations.get(kind, 0) + 1
            return first or rec.chunks - max(rec.flushed, 0) >= self.every

    def flush(self, trial_id: int | None) -> None:
        with self._lock:
            rec = self.trials.get(trial_id) if trial_id is not None else None
            if trial_id is None or rec is None or rec.flushed == rec.chunks:
                return
            payload, chunks = rec.payload(trial_id), rec.chunks
            try:
                with self.store.session() as s:
                    safety_events.record_counts(s, self.campaign_id, trial_id, payload)
            except Exception as exc:  # noqa: BLE001 - a DB hiccup must not stop the robot
                self._warn(f"could not store trial {trial_id}'s safety counts yet: {_line(exc)}")
                return
            rec.flushed = chunks

    def flush_all(self) -> None:
        for trial_id in list(self.trials):
            self.flush(trial_id)


class Guard:
    """One connection's limiter and stop. `record_stop(reason, detail)` stores a stop
    through the service (the router passes `service.safety.estop`)."""

    def __init__(
        self,
        spec: Safety | None,
        log: SafetyLog,
        record_stop: Callable[[str, str], object],
        say: Callable[[str], None],
    ):
        self.limiter = Limiter(spec) if spec is not None else None
        self.log, self.record_stop, self.say = log, record_stop, say
        self.unsaved_stop: tuple[int, str, str] | None = None  # a stop the store refused
        self.due: int | None = None

    @property
    def active(self) -> bool:
        return self.limiter is not None

    def new_trial(self) -> None:
        if self.limiter is not None:
            self.limiter.reset()

    def stopped(self, stop: Stop | None) -> bytes | str | None:
        """The reply while the robot is stopped (in the store, or here after a refused
        write, retried on each call), else None."""
        reason = stop.reason if stop is not None else None
        if self.unsaved_stop is not None:
            reason = self.unsaved_stop[1]
            self._save_stop(*self.unsaved_stop)
        if reason is None:
            return None
        held = self.limiter.hold_chunk() if self.limiter is not None else None
        if held is None:
            return (
                f"the robot is stopped ({reason}): the router forwards no actions until the "
                "operator resumes"
            )
        return wire.packb({"actions": held})

    def reply(self, trial_id: int, actions: np.ndarray) -> bytes | str:
        """The robot's reply frame for one chunk from the policy server."""
        assert self.limiter is not None  # only called with limits
        checked = self.limiter.check(actions)
        if self.log.count(trial_id, checked):
            self.due = trial_id
        if checked.action == "stop":
            first = checked.violations[0]
            detail = "; ".join(f"{v.kind}: {v.where}: {v.detail}" for v in checked.violations)
            self.say(f"trial {trial_id}: {SAFETY_STOP.format(first.reason)}")
            self._save_stop(trial_id, SAFETY_STOP.format(first.reason), detail)
            self.log.flush(trial_id)
        if checked.actions is None:
            first = checked.violations[0]
            return (
                f"the router held this chunk ({first.reason}) and has no earlier action of "
                "this trial to hold: no action was sent"
            )
        return wire.packb({"actions": checked.actions})

    def settle(self) -> None:
        if self.due is not None:
            self.due, trial_id = None, self.due
            self.log.flush(trial_id)

    def _save_stop(self, trial_id: int, reason: str, detail: str) -> None:
        try:
            self.record_stop(reason, detail)
        except Exception as exc:  # noqa: BLE001 - keep holding here; store it at the next call
            self.unsaved_stop = (trial_id, reason, detail)
            self.say(f"trial {trial_id}: could not store the stop yet: {_line(exc)}")
            return
        self.unsaved_stop = None


def _line(exc: Exception) -> str:
    return str(exc).splitlines()[0] if str(exc) else type(exc).__name__
