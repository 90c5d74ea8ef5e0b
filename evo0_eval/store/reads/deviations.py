"""Reads for the report's deviations section and Cochran's Q: what departed from the plan
(invalid, skipped, amended, undone, unblinded trials; protocol changes; imports without
initial conditions) and the per-block success patterns of 3+ policies."""

from __future__ import annotations

from sqlalchemy import Integer, and_, case, cast, func, select
from sqlalchemy.orm import Session, aliased

from evo0_eval.store.reads.counts import (
    AuditEvent,
    DeviationFacts,
    InvalidTrial,
    SkippedTrial,
    frozen_map,
)
from evo0_eval.store.schema import models as m
from evo0_eval.store.writes import lookups

SKIPPED = m.SKIPPED

DEVIATION_LIST_MAX = 50
"""Invalid, skipped trials and audit events listed one by one per campaign; the rest counted."""
AUDITED_KINDS = ("amend", "undo", "unblind")


def deviation_facts(session: Session, campaign_ids: list[int]) -> dict[int, DeviationFacts]:
    """Per campaign: invalid trials (reason, replaced?), amend/undo/unblind events, skipped
    trials, events recorded under another protocol hash, and whether an import recorded its
    initial conditions. A few indexed reads per campaign, never one row per valid trial."""
    return {cid: _facts(session, cid) for cid in campaign_ids}


def _facts(session: Session, cid: int) -> DeviationFacts:
    t, e, o = m.Trial, m.Event, m.Outcome
    repl = aliased(m.Trial)
    replaced = (
        select(func.count())
        .select_from(repl)
        .where(repl.replaces_id == t.id, repl.status == m.DONE)
        .scalar_subquery()
    )
    # `seq + 0`: ordered by the bare seq, SQLite walks ix_trials_campaign_seq over every
    # trial to skip the sort instead of the status index's few rows
    invalid_q = (
        select(t.id, t.task, t.condition, t.level, t.policy, t.invalid_reason, replaced)
        .where(t.campaign_id == cid, t.status == m.INVALID)
        .order_by(t.seq + 0)
    )
    invalid = [
        InvalidTrial(*r[:6], bool(r[6]))
        for r in session.execute(invalid_q.limit(DEVIATION_LIST_MAX))
    ]
    invalid_total = lookups.count_status(session, cid, m.INVALID)
    skipped_q = (
        select(t.id, t.task, t.condition, t.level, t.policy)
        .where(t.campaign_id == cid, t.status == SKIPPED)
        .order_by(t.seq + 0)
    )
    skipped = [SkippedTrial(*r) for r in session.execute(skipped_q.limit(DEVIATION_LIST_MAX))]
    events = [
        AuditEvent(k, tid, at, (p or {}).get("reason"))
        for k, tid, at, p in session.execute(
            select(e.kind, e.trial_id, e.at, e.payload)
            .where(e.campaign_id == cid, e.kind.in_(AUDITED_KINDS))
            .order_by(e.id)
            .limit(DEVIATION_LIST_MAX)
        )
    ]
    counts = dict(
        session.execute(
            select(e.kind, func.count())
            .where(e.campaign_id == cid, e.kind.in_(AUDITED_KINDS))
            .group_by(e.kind)
        ).all()
    )
    camp = session.get(m.Campaign, cid)
    changes, initials, imported, complete = [], True, False, False
    for kind, tid, at, payload in session.execute(
        select(e.kind, e.trial_id, e.at, e.payload).where(
            e.campaign_id == cid, e.kind.in_(("created", "import"))
        )
    ):
        sha = (payload or {}).get("sha256")
        if sha and camp is not None and sha != camp.protocol_sha256:
            changes.append(AuditEvent(kind, tid, at, f"recorded under protocol {sha[:12]}"))
        if kind == "import":
            imported = True
            initials = bool((payload or {}).get("initials_recorded", False))
            complete = bool((payload or {}).get("plan_complete", False))
    last = None  # a scan of the campaign's outcomes: only when there is an unblinding to date
    if counts.get("unblind"):
        last = session.scalar(
            select(func.max(o.recorded_at))
            .select_from(t)
            .join(o, o.id == t.outcome_id)
            .where(t.campaign_id == cid)
        )
    return DeviationFacts(
        campaign_id=cid,
        invalid=tuple(invalid),
        invalid_total=invalid_total,
        events=tuple(events),
        event_counts=frozen_map(counts),
        last_scored=last,
        skipped=tuple(skipped),
        skipped_total=lookups.count_status(session, cid, SKIPPED),
        pending_total=lookups.count_status(session, cid, m.PENDING) if counts.get("unblind") else 0,
        protocol_changes=tuple(changes),
        initials_recorded=initials,
        imported=imported,
        import_complete=complete,
    )


def outcome_patterns(
    session: Session, campaign_id: int, policies: list[str]
) -> dict[tuple, dict[tuple[int, ...], int]]:
    """Per cell: how many initial conditions (blocks) gave each success pattern across
    `policies` (1/0 per policy, in order), over blocks every policy ran exactly once: the
    data of Cochran's Q. Two GROUP BYs, like `pairs_query`; never one row per trial."""
    t, o = m.Trial, m.Outcome
    cols = []
    for i, p in enumerate(policies):
        cols.append(func.max(case((t.policy == p, cast(o.success, Integer)))).label(f"s{i}"))
        cols.append(func.sum(case((t.policy == p, 1), else_=0)).label(f"n{i}"))
    inner = (
        select(t.task, t.condition, t.level, *cols)
        .select_from(t)
        .join(o, o.id == t.outcome_id)
        .where(
            t.campaign_id == campaign_id,
            t.status == m.DONE,
            t.policy.in_(policies),
            o.success.is_not(None),
        )
        .group_by(t.task, t.condition, t.level, t.initial_index)
        .subquery()
    )
    once = and_(*[inner.c[f"n{i}"] == 1 for i in range(len(policies))])
    pattern = [inner.c[f"s{i}"] for i in range(len(policies))]
    q = (
        select(inner.c.task, inner.c.condition, inner.c.level, *pattern, func.count())
        .where(once)
        .group_by(inner.c.task, inner.c.condition, inner.c.level, *pattern)
    )
    out: dict[tuple, dict[tuple[int, ...], int]] = {}
    for row in session.execute(q):
        key, pat, count = tuple(row[:3]), tuple(int(x) for x in row[3:-1]), int(row[-1])
        out.setdefault(key, {})[pat] = count
    return out
