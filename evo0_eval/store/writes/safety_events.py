"""The store side of the router's safety limits: append-only events, never a trial or an
outcome (so none needs the campaign lease, as `rollouts.record_route` explains).

- `estop`: the robot was stopped (a safety limit with `on_violation: stop`, the console's
  Stop robot button, `POST /api/v1/estop`, `evo0-eval estop`): who, why, from where, and
  the trial that was running. The router forwards no action from then on.
- `estop_resume`: the operator's explicit resume; the next trial may start again.
- `safety`: one trial's cumulative counts of checked, clamped, held and stopped chunks and of
  each kind of violation (the latest record of a trial is its whole record).
"""

from __future__ import annotations

from sqlalchemy.orm import Session

from evo0_eval.store.schema import models as m
from evo0_eval.store.writes.journal import add_event, storable

STOP, RESUME, COUNTS = "estop", "estop_resume", "safety"  # events.kind is String(16)
REASON_MAX = 500


def record_stop(
    session: Session,
    campaign_id: int,
    trial_id: int | None,
    who: str,
    reason: str,
    source: str,
    detail: str = "",
) -> m.Event:
    """Append an `estop` event and commit it at once: the router watches the events table."""
    reason = reason.strip()[:REASON_MAX]
    storable("the stop", reason=reason, operator=who, detail=detail)
    payload = {"reason": reason, "source": source}
    if detail:
        payload["detail"] = detail[:4000]
    event = add_event(session, campaign_id, trial_id, STOP, who, payload)
    session.commit()
    return event


def record_resume(session: Session, campaign_id: int, who: str, stop_id: int) -> m.Event:
    storable("the resume", operator=who)
    event = add_event(session, campaign_id, None, RESUME, who, {"stop": stop_id})
    session.commit()
    return event


def record_counts(session: Session, campaign_id: int, trial_id: int, payload: dict) -> None:
    """A trial's cumulative safety counts (the router's; no lease, as for `route`)."""
    add_event(session, campaign_id, trial_id, COUNTS, "router", dict(payload))
    session.commit()
