"""`export`: one row per trial (CSV or JSON Lines), streamed from the store.

The columns are exactly what `import` reads back, so export -> import reproduces a campaign.
CSV cells that could run as spreadsheet formulas get a leading apostrophe (undone by import).
"""

from __future__ import annotations

import csv
import itertools
import json
from collections.abc import Iterator
from datetime import datetime
from typing import IO, Any

from sqlalchemy import select
from sqlalchemy.orm import Session

from evo0_eval.report.escape import csv_cell
from evo0_eval.store import models as m

COLUMNS = ("campaign", "trial", "seq", "task", "condition", "level", "initial", "policy",
           "code", "status", "success", "score", "stages", "tags", "notes", "operator",
           "started_at", "ended_at", "recorded_at", "binding", "artifact", "invalid_reason",
           "replaces")
CHUNK = 10_000


def _query(campaign_ids: list[int]):
    t, o, s = m.Trial, m.Outcome, m.OutcomeStage
    return (select(t.campaign_id, t.id, t.seq, t.task, t.condition, t.level, t.initial,
                   t.policy, t.code, t.status, o.success, o.score, o.tags, o.notes,
                   o.operator, o.started_at, o.ended_at, o.recorded_at, t.binding, t.artifact,
                   t.invalid_reason, t.replaces_id, s.stage, s.passed)
            .select_from(t).outerjoin(o, o.id == t.outcome_id)
            .outerjoin(s, s.outcome_id == o.id)
            .where(t.campaign_id.in_(campaign_ids))
            .order_by(t.campaign_id, t.seq, s.position))


def trial_rows(session: Session, campaign_ids: list[int]) -> Iterator[dict[str, Any]]:
    """Dicts in COLUMNS order; `stages` is {stage: passed} (None without stages)."""
    result = session.execute(_query(campaign_ids).execution_options(yield_per=CHUNK))
    for _trial, group in itertools.groupby(result, key=lambda r: r[1]):
        rows = list(group)
        first = rows[0]
        stages = {r[-2]: bool(r[-1]) for r in rows if r[-2] is not None} or None
        values = list(first[:12]) + [stages] + list(first[12:22])
        d = dict(zip(COLUMNS, values))
        d["tags"] = list(d["tags"] or [])
        d["notes"] = d["notes"] or ""
        yield d


def _iso(t: datetime | None) -> str | None:
    return t.isoformat() if t else None


def write_jsonl(rows: Iterator[dict], out: IO[str]) -> int:
    count = 0
    for d in rows:
        for key in ("started_at", "ended_at", "recorded_at"):
            d[key] = _iso(d[key])
        if d["success"] is not None:
            d["success"] = bool(d["success"])
        out.write(json.dumps(d, ensure_ascii=False) + "\n")
        count += 1
    return count


def csv_values(d: dict) -> list[Any]:
    """Spreadsheet-friendly: y/n for booleans, stage=y|n lists, comma-separated tags."""
    out = []
    for key in COLUMNS:
        v = d[key]
        if key == "success":
            v = "" if v is None else ("y" if v else "n")
        elif key == "stages":
            v = "" if v is None else ",".join(f"{k}={'y' if p else 'n'}" for k, p in v.items())
        elif key == "tags":
            v = ",".join(v)
        elif isinstance(v, datetime):
            v = v.isoformat()
        out.append("" if v is None else csv_cell(v))
    return out


def write_csv(rows: Iterator[dict], out: IO[str]) -> int:
    w = csv.writer(out)
    w.writerow(COLUMNS)
    count = 0
    for d in rows:
        w.writerow(csv_values(d))
        count += 1
    return count
