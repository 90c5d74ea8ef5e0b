"""Binary outcomes per station, for the station-stratified test a protocol can ask for
(`analysis: {stratify: station}`): several stations may differ (lighting, wear, the person
scoring), so the report can hold station constant while it compares policies."""

from __future__ import annotations

from sqlalchemy import case, func, select
from sqlalchemy.orm import Session

from evo0_eval.store.schema import models as m


def binary_by_station(session: Session, campaign_id: int) -> list[tuple]:
    """(station or None, policy, successes, scored) over the campaign's scored binary trials
    (current outcomes with a success value), in station then policy order."""
    t, o = m.Trial, m.Outcome
    rows = session.execute(
        select(o.station, t.policy, func.sum(case((o.success.is_(True), 1), else_=0)), func.count())
        .select_from(t)
        .join(o, o.id == t.outcome_id)
        .where(t.campaign_id == campaign_id, t.status == m.DONE, o.success.is_not(None))
        .group_by(o.station, t.policy)
    ).all()
    return sorted(
        ((st, pol, int(k), int(n)) for st, pol, k, n in rows),
        key=lambda r: ("" if r[0] is None else r[0], r[1]),
    )
