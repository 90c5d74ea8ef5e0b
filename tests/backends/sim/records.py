"""Every stored field of every trial of a campaign, minus what depends on the clock, so two
runs that should be identical can be compared field by field (worker counts, start methods,
resume). Display codes are left out: each campaign draws its own from a secret (structural
blinding), so two campaigns never share them."""

from __future__ import annotations

TIMING = {"wall_s", "latency_ms", "latency_p50_ms", "latency_p95_ms"}


def _extra(extra: dict) -> dict:
    return {k: v for k, v in (extra or {}).items() if k not in TIMING}


def trial_records(store, campaign_id: int) -> list[dict]:
    """One dict per trial, ordered by seq: identity, status, binding, invalid reason, and the
    current outcome (success, score, stages, tags, notes, operator, extra minus timings)."""
    from sqlalchemy import select

    from evo0_eval.store.schema import models as m

    with store.session() as s:
        trials = s.scalars(
            select(m.Trial).where(m.Trial.campaign_id == campaign_id).order_by(m.Trial.seq)
        ).all()
        out = []
        for t in trials:
            o = t.outcome
            out.append(
                {
                    "seq": t.seq,
                    "task": t.task,
                    "condition": t.condition,
                    "level": t.level,
                    "initial": t.initial,
                    "initial_index": t.initial_index,
                    "policy": t.policy,
                    "pair": t.pair,
                    "status": t.status,
                    "binding": t.binding,
                    "artifact": t.artifact,
                    "invalid_reason": t.invalid_reason,
                    "replaces_seq": t.replaces_id and s.get(m.Trial, t.replaces_id).seq,
                    "outcome": None
                    if o is None
                    else {
                        "version": o.version,
                        "success": o.success,
                        "score": o.score,
                        "tags": list(o.tags),
                        "notes": o.notes,
                        "operator": o.operator,
                        "reason": o.reason,
                        "extra": _extra(o.extra),
                        "stages": [(st.position, st.stage, st.passed) for st in o.stages],
                    },
                }
            )
        return out
