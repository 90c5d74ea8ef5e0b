"""A sim trial's execution metrics, from its policy loop (`episode.play`).

Stored in the outcome's `extra` beside the scene's metrics: `duration_s` is the rollout's
simulated time (what a real rollout's wall time corresponds to; the loop's own wall time
stays `wall_s`), `policy_calls` and `latency_p50_ms` / `latency_p95_ms` are the policy's
own record where it keeps one (a remote or torch policy counts its server or model queries,
as the router counts a robot's: one chunk, one call), else the loop's `act()` calls and
their times.
"""

from __future__ import annotations

from evo0_eval.stats.execution import latency_record


def execution_extra(info: dict, policy) -> dict:
    """The metrics for the outcome's `extra`; takes the loop's `act_ms` out of `info`."""
    act_ms = info.pop("act_ms", [])
    own = policy.latency_summary() if hasattr(policy, "latency_summary") else {}
    latency = own if own.get("policy_calls") else latency_record(act_ms)
    return {**latency, "duration_s": info.get("sim_time_s")}
