"""Read-only summaries of campaigns, aggregated in SQL."""

from __future__ import annotations

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from evo0_eval.errors import UserError
from evo0_eval.protocol.cellkey import CellKey
from evo0_eval.protocol.stored import plan_of, stored_plan
from evo0_eval.store.schema import models as m
from evo0_eval.store.writes import lookups

STATUSES = (m.DONE, m.PENDING, m.INVALID, m.SKIPPED)


def _status_counts(session: Session, campaign_ids: list[int] | None = None):
    q = select(
        m.Trial.campaign_id,
        m.Trial.task,
        m.Trial.condition,
        m.Trial.level,
        m.Trial.status,
        func.count(),
    ).group_by(m.Trial.campaign_id, m.Trial.task, m.Trial.condition, m.Trial.level, m.Trial.status)
    if campaign_ids is not None:
        q = q.where(m.Trial.campaign_id.in_(campaign_ids))
    return session.execute(q).all()


def progress(
    session: Session, campaign_id: int, cell: CellKey
) -> tuple[dict[str, int], dict[str, int]]:
    """(whole campaign, one cell) trial counts per status, for the operator's progress line."""
    total = {st: 0 for st in STATUSES}
    in_cell = dict(total)
    for _, task, cond, level, st, n in _status_counts(session, [campaign_id]):
        total[st] += n
        if CellKey(task, cond, level) == cell:
            in_cell[st] += n
    return total, in_cell


def campaign_status(session: Session, campaign_id: int | None, decisions=None) -> dict:
    """Counts per cell and overall. `decisions(session, campaign_id, protocol, pending)`, when
    given, returns each cell's sequential-stopping state (`stopping.cell_decisions`): handed
    in by the service layer, because the store does not import the stopping rules above it.
    The plan is read from the pinned JSON (`protocol.stored`) where that covers it; an
    active stopping rule or a sweep parses the protocol, and `decisions` then gets the
    validated protocol instead of the plan."""
    if campaign_id is None:
        camps = lookups.all_campaigns(session)
        if not camps:
            raise UserError("no campaigns in this database yet; start one with `evo0-eval run`")
        camp = camps[-1]
    else:
        camp = lookups.get_campaign(session, campaign_id)
    plan, protocol = stored_plan(camp.protocol_json), None
    if plan is None or (plan.stopping and decisions is not None):
        protocol = lookups.campaign_protocol(camp)
        plan = plan_of(protocol)
    cells = {
        key: {**key._asdict(), **{st: 0 for st in STATUSES}, "planned": planned}
        for key, planned in plan.cells
    }
    for _, task, cond, level, st, n in _status_counts(session, [camp.id]):
        cells[CellKey(task, cond, level)][st] += n
    if decisions is not None:
        pending = {key: c[m.PENDING] for key, c in cells.items()}
        given = protocol if protocol is not None else plan
        for key, decision in decisions(session, camp.id, given, pending).items():
            cells[key]["decision"] = decision  # beside its `skipped` count
    for c in cells.values():  # a partial import has fewer rows than planned, none pending
        c["incomplete"] = c["done"] + c[m.SKIPPED] < c["planned"]
    totals = {st: sum(c[st] for c in cells.values()) for st in STATUSES}
    return {
        "campaign": camp.id,
        "protocol": camp.protocol_name,
        "version": camp.protocol_version,
        **totals,
        "planned": sum(c["planned"] for c in cells.values()),
        "incomplete_cells": sum(c["incomplete"] for c in cells.values()),
        "finished": camp.finished_at is not None,
        "cells": list(cells.values()),
    }


def campaign_list(session: Session) -> list[dict]:
    counts: dict[int, dict[str, int]] = {}
    for cid, _, _, _, st, n in _status_counts(session):
        counts.setdefault(cid, {s: 0 for s in STATUSES})[st] += n
    return [
        {
            "id": c.id,
            "protocol": c.protocol_name,
            "version": c.protocol_version,
            "seed": c.seed,
            "backend": c.backend,
            "created_at": c.created_at.isoformat(),
            "sha256": c.protocol_sha256,
            **counts.get(c.id, {s: 0 for s in STATUSES}),
        }
        for c in lookups.all_campaigns(session)
    ]


def trial_list(
    session: Session,
    campaign_id: int,
    *,
    pending_only: bool = False,
    limit: int | None = None,
    with_policy: bool = False,
) -> list[dict]:
    """Trials in execution order (`status --trials`, `status --next N`). The policy is only
    included when the caller has checked the campaign is revealed (evo0_eval.blinding)."""
    q = select(m.Trial).where(m.Trial.campaign_id == campaign_id)
    if pending_only:
        q = q.where(m.Trial.status == m.PENDING)
    q = q.order_by(m.Trial.seq)
    if limit is not None:
        q = q.limit(limit)
    rows = []
    for t in session.scalars(q):
        row = {
            "trial": t.id,
            "seq": t.seq,
            "task": t.task,
            "condition": t.condition,
            "level": t.level,
            "initial": t.initial,
            "code": t.code,
            "status": t.status,
        }
        if with_policy:
            row["policy"] = t.policy
        rows.append(row)
    return rows
