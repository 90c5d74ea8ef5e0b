"""Per-trial call latency and faults, stored as append-only `route` events.

The router holds no campaign lease, so it never touches a trial: it appends a `route` event
(`rollouts.record_route`) with the trial's cumulative record — calls, p50/p95 of the upstream
round trip in ms, the rollout's duration as the router sees it (`duration_s`: from the
first call's request to the latest reply), the fault count and the first fault's reason —
when a server fault
happens (at once: the operator session acts on it at its next prompt), every `every` calls,
when a connection moves on to another trial, and when a connection or the router closes.
The latest record of a trial is its whole record (`route_events.route_stats`).

Per-trial latency is an arm's fingerprint (two servers' p50s split the trials cleanly by
policy), so `route_view` shows a blinded, unfinished campaign's records only as totals over
all its trials; per trial, with the policy and each fault's full detail, once the campaign
is revealed (`evo0_eval.blinding`).
"""

from __future__ import annotations

import sys
import threading
import time
from dataclasses import dataclass, field

from evo0_eval.store.reads import route_events
from evo0_eval.store.writes import lookups, rollouts


@dataclass
class _Trial:
    latencies_ms: list[float] = field(default_factory=list)
    faults: int = 0
    fault: str = ""
    detail: str = ""
    flushed: tuple[int, int] = (0, 0)  # (calls, faults) in the last stored record
    first_s: float = 0.0  # perf_counter when the trial's first call was sent
    last_s: float = 0.0  # ... and when its latest reply came back

    def payload(self, trial_id: int) -> dict:
        import numpy as np

        out: dict = {"trial": trial_id, "calls": len(self.latencies_ms), "faults": self.faults}
        if self.latencies_ms:
            p50, p95 = np.percentile(self.latencies_ms, [50, 95])
            out.update(
                p50_ms=round(float(p50), 3),
                p95_ms=round(float(p95), 3),
                mean_ms=round(float(np.mean(self.latencies_ms)), 3),
                duration_s=round(self.last_s - self.first_s, 3),
            )
        if self.fault:
            out["fault"] = self.fault
        if self.detail:
            out["detail"] = self.detail
        return out


class RouteLog:
    """Thread-safe: every robot connection of one router records into one log, which
    writes through its own session (`store.session()`) under a lock."""

    def __init__(self, store, campaign_id: int, every: int = 50, warn=None):
        self.store = store
        self.campaign_id = campaign_id
        self.every = every
        self.trials: dict[int, _Trial] = {}
        self._lock = threading.Lock()
        self._warn = warn or (lambda text: print(f"evo0-eval route: {text}", file=sys.stderr))

    def call(self, trial_id: int, latency_ms: float) -> bool:
        """Count one call; True when the trial's record is due to be stored. The caller
        flushes after relaying the reply, so the robot never waits on a DB commit."""
        now = time.perf_counter()
        with self._lock:
            rec = self.trials.setdefault(trial_id, _Trial())
            if not rec.latencies_ms:  # the rollout, as the router sees it, starts here
                rec.first_s = now - latency_ms / 1000.0
            rec.last_s = now
            rec.latencies_ms.append(latency_ms)
            return len(rec.latencies_ms) - rec.flushed[0] >= self.every

    def fault(self, trial_id: int, reason: str, detail: str = "") -> None:
        with self._lock:
            rec = self.trials.setdefault(trial_id, _Trial())
            rec.faults += 1
            if not rec.fault:
                rec.fault, rec.detail = reason, detail
        self.flush(trial_id)

    def failed(self, trial_id: int) -> str:
        """The reason this trial's server failed, '' if it did not."""
        with self._lock:
            rec = self.trials.get(trial_id)
            return rec.fault if rec else ""

    def flush(self, trial_id: int | None) -> None:
        """Store the trial's record if it changed since the last one. A database that stays
        busy is warned about and retried at the next flush; routing goes on."""
        with self._lock:
            rec = self.trials.get(trial_id) if trial_id is not None else None
            if (
                trial_id is None
                or rec is None
                or rec.flushed == (len(rec.latencies_ms), rec.faults)
            ):
                return
            payload, state = rec.payload(trial_id), (len(rec.latencies_ms), rec.faults)
            try:
                with self.store.session() as s:
                    rollouts.record_route(s, self.campaign_id, trial_id, payload)
            except Exception as exc:  # noqa: BLE001 - a DB hiccup must not stop the robot
                self._warn(
                    f"could not store trial {trial_id}'s latency record yet: "
                    f"{str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
                )
                return
            rec.flushed = state

    def flush_all(self) -> None:
        for trial_id in list(self.trials):
            self.flush(trial_id)


def totals(records: dict[int, dict]) -> dict:
    """What a blinded reader may see: counts and the call-weighted mean latency over every
    trial (exact: each record carries its mean; older records fall back to their p50)."""
    calls = sum(int(rec.get("calls", 0)) for rec in records.values())
    weighted = sum(
        float(rec.get("mean_ms", rec.get("p50_ms", 0.0)) or 0.0) * int(rec.get("calls", 0))
        for rec in records.values()
    )
    return {
        "trials": len(records),
        "calls": calls,
        "mean_ms": round(weighted / calls, 3) if calls else None,
        "faults": sum(int(rec.get("faults", 0)) for rec in records.values()),
        "faulted_trials": sum(1 for rec in records.values() if rec.get("fault")),
    }


def route_view(session, campaign_id: int) -> dict:
    """`route --stats`: {"revealed", "totals", "trials"}; `trials` (each record with its
    trial's policy) is empty while the campaign is hidden."""
    from evo0_eval import blinding

    camp = lookups.get_campaign(session, campaign_id)
    records = route_events.route_stats(session, campaign_id)
    revealed = blinding.is_revealed(session, camp)
    rows = []
    if revealed:
        for trial_id, rec in sorted(records.items()):
            rows.append(
                {**rec, "trial": trial_id, "policy": lookups.get_trial(session, trial_id).policy}
            )
    return {"revealed": revealed, "totals": totals(records), "trials": rows}
