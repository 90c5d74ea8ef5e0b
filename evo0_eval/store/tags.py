"""The report's failure-tag breakdown: how many failed trials carry each tag, per policy."""

from __future__ import annotations

import json

from sqlalchemy import Text, cast, func, select
from sqlalchemy.orm import Session

from evo0_eval.store import models as m

def _totals_query(campaign_ids: list[int]):
    """Scored trials per cell, policy and cached success: a prefix of ix_trials_cell."""
    t = m.Trial
    keys = (t.campaign_id, t.task, t.condition, t.level, t.policy, t.status, t.success)
    # status is grouped, not filtered: with `status = 'done'` in the WHERE, SQLite sorts
    # every trial in a temp b-tree (1.6 s at 1M) instead of streaming the index (0.3 s)
    return (select(t.campaign_id, t.policy, t.status, t.success, func.count())
            .where(t.campaign_id.in_(campaign_ids)).group_by(*keys))


TagCount = tuple[int, str, str, int, int, int]
"""(campaign, policy, tag, failed trials with the tag, failed trials, scored trials)."""


def failure_tags(session: Session, campaign_ids: list[int]) -> list[TagCount]:
    """Per campaign and policy: how many failed trials carry each failure tag (the scene's
    own checks in sim, the operator's in the lab), beside the failed and scored counts.

    The counts come from `trials` alone (its cached current success, grouped in the order
    of `ix_trials_cell`, so SQLite streams the index); only failed trials with tags are
    joined to their outcome, grouped on the tags list as text (a JSON column has no
    equality on PostgreSQL; its text groups on both databases), so Python folds one row
    per distinct tag list, never one per trial. A tag counts once per trial; failed means
    success is false (ring scores have no failure). At 1M trials: 1.25 s -> ~0.6 s."""
    if not campaign_ids:
        return []
    t, o = m.Trial, m.Outcome
    totals: dict[tuple[int, str], list[int]] = {}
    for cid, policy, status, success, n in session.execute(_totals_query(campaign_ids)):
        if status != m.DONE:
            continue
        tot = totals.setdefault((cid, policy), [0, 0])
        tot[0] += int(n)
        tot[1] += int(n) if success is False else 0
    tags: dict[tuple[int, str], dict[str, int]] = {}
    tagged = (select(t.campaign_id, t.policy, cast(o.tags, Text), func.count())
              .select_from(t).join(o, o.id == t.outcome_id)
              .where(t.campaign_id.in_(campaign_ids), t.status == m.DONE,
                     t.success.is_(False), cast(o.tags, Text) != "[]")
              .group_by(t.campaign_id, t.policy, cast(o.tags, Text)))
    for cid, policy, raw, n_failed in session.execute(tagged):
        listed = json.loads(raw) if raw else None
        if not isinstance(listed, list):
            continue
        per = tags.setdefault((cid, policy), {})
        for tag in dict.fromkeys(str(x) for x in listed):
            per[tag] = per.get(tag, 0) + int(n_failed)
    return [(cid, policy, tag, count, totals[(cid, policy)][1], totals[(cid, policy)][0])
            for (cid, policy), per in sorted(tags.items())
            for tag, count in sorted(per.items(), key=lambda kv: (-kv[1], kv[0]))]
