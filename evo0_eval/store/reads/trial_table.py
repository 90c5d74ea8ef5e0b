"""The rows `export` writes: one dict per trial, streamed in chunks from the store.

The query lives here (all SQL is in `store/`); `transfer.exporter` only formats the dicts.
"""

from __future__ import annotations

import itertools
from collections.abc import Iterator
from typing import Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from evo0_eval.store.schema import models as m

COLUMNS = (
    "campaign",
    "trial",
    "seq",
    "task",
    "condition",
    "level",
    "initial",
    "policy",
    "code",
    "status",
    "success",
    "score",
    "stages",
    "tags",
    "notes",
    "operator",
    "started_at",
    "ended_at",
    "recorded_at",
    "binding",
    "artifact",
    "invalid_reason",
    "replaces",
    "station",
)
CHUNK = 10_000


def _query(campaign_ids: list[int]):
    t, o, s = m.Trial, m.Outcome, m.OutcomeStage
    return (
        select(
            t.campaign_id,
            t.id,
            t.seq,
            t.task,
            t.condition,
            t.level,
            t.initial,
            t.policy,
            t.code,
            t.status,
            o.success,
            o.score,
            o.tags,
            o.notes,
            o.operator,
            o.started_at,
            o.ended_at,
            o.recorded_at,
            t.binding,
            t.artifact,
            t.invalid_reason,
            t.replaces_id,
            o.station,
            s.stage,
            s.passed,
        )
        .select_from(t)
        .outerjoin(o, o.id == t.outcome_id)
        .outerjoin(s, s.outcome_id == o.id)
        .where(t.campaign_id.in_(campaign_ids))
        .order_by(t.campaign_id, t.seq, s.position)
    )


def trial_rows(session: Session, campaign_ids: list[int]) -> Iterator[dict[str, Any]]:
    """Dicts in COLUMNS order; `stages` is {stage: passed} (None without stages). Streamed
    (`yield_per`) so a million-trial export never holds the campaign in memory."""
    result = session.execute(_query(campaign_ids).execution_options(yield_per=CHUNK))
    for _trial, group in itertools.groupby(result, key=lambda r: r[1]):
        rows = list(group)
        first = rows[0]
        stages = {r[-2]: bool(r[-1]) for r in rows if r[-2] is not None} or None
        values = list(first[:12]) + [stages] + list(first[12:23])
        d = dict(zip(COLUMNS, values))
        d["tags"] = list(d["tags"] or [])
        d["notes"] = d["notes"] or ""
        yield d
