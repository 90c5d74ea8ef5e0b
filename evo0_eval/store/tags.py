"""The report's failure-tag breakdown: how many failed trials carry each tag, per policy."""

from __future__ import annotations

import json

from sqlalchemy import Text, case, cast, func, select
from sqlalchemy.orm import Session

from evo0_eval.store import models as m

TagCount = tuple[int, str, str, int, int, int]
"""(campaign, policy, tag, failed trials with the tag, failed trials, scored trials)."""


def failure_tags(session: Session, campaign_ids: list[int]) -> list[TagCount]:
    """Per campaign and policy: how many failed trials carry each failure tag (the scene's
    own checks in sim, the operator's in the lab), beside the failed and scored counts.

    One GROUP BY over scored trials and their current outcome, keyed on the tags list as
    text (a JSON column has no equality on PostgreSQL; its text groups on both databases),
    so Python folds one row per distinct tag list, never one per trial. A tag counts once
    per trial; failed means success is false (ring scores have no failure)."""
    if not campaign_ids:
        return []
    t, o = m.Trial, m.Outcome
    failed = case((o.success.is_(False), 1), else_=0)
    q = (select(t.campaign_id, t.policy, cast(o.tags, Text), func.count(), func.sum(failed))
         .select_from(t).join(o, o.id == t.outcome_id)
         .where(t.campaign_id.in_(campaign_ids), t.status == m.DONE)
         .group_by(t.campaign_id, t.policy, cast(o.tags, Text)))
    totals: dict[tuple[int, str], list[int]] = {}
    tags: dict[tuple[int, str], dict[str, int]] = {}
    for cid, policy, raw, n, n_failed in session.execute(q):
        key = (cid, policy)
        tot = totals.setdefault(key, [0, 0])
        tot[0] += int(n)
        tot[1] += int(n_failed or 0)
        listed = json.loads(raw) if raw else None
        if not n_failed or not isinstance(listed, list):
            continue
        per = tags.setdefault(key, {})
        for tag in dict.fromkeys(str(x) for x in listed):
            per[tag] = per.get(tag, 0) + int(n_failed)
    return [(cid, policy, tag, count, totals[(cid, policy)][1], totals[(cid, policy)][0])
            for (cid, policy), per in sorted(tags.items())
            for tag, count in sorted(per.items(), key=lambda kv: (-kv[1], kv[0]))]
