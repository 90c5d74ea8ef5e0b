"""The store side of policy-server identity: append-only `identity` events.

One event per metadata frame the router or a remote client read (before trial 1 and at every
reconnect), with the policy, its binding, the frame's fingerprint and the server-given
checkpoint hash (`policies.identity`). It belongs to no trial (`trial_id` NULL): a reconnect
lands during some trial, and tying the fingerprint to that trial would name its policy to
anyone who can read the trial's events. No lease, as for `rollouts.record_route`: the router
runs beside the process that holds the campaign, and the event changes no trial or outcome.
"""

from __future__ import annotations

from sqlalchemy.orm import Session

from evo0_eval.store.schema import models as m
from evo0_eval.store.writes.journal import add_event

IDENTITY = "identity"  # events.kind is String(16)


def record_identity(session: Session, campaign_id: int, face: str, payload: dict) -> m.Event:
    """Append one `identity` event (policy, binding, fingerprint, checkpoint, changed,
    allowed) and commit it."""
    event = add_event(session, campaign_id, None, IDENTITY, face, dict(payload))
    session.commit()
    return event
