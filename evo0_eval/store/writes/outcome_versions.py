"""Outcome versions: a score appends a new version of a trial's outcome and makes it current,
an amend appends another with a reason, and an undo sends the last scored trial back to
pending; no version is ever overwritten, so the audit keeps each one.

Each write commits before it returns, in one transaction. A write given `lease=` (a
`store.leases.locks.Lease`) proves, as the first statement of that same transaction, that its
run still holds the campaign; otherwise it rolls back and raises, so two runs never both write.
The guarded status UPDATE makes a double tap or a second face refuse in one line.
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime
from typing import TYPE_CHECKING

from sqlalchemy import func, select, update
from sqlalchemy.orm import Session

from evo0_eval.errors import UserError
from evo0_eval.protocol.cellkey import CellKey
from evo0_eval.store.schema import models as m
from evo0_eval.store.writes.journal import add_event, storable, utcnow
from evo0_eval.store.writes.lifecycle import unfinish_if_pending
from evo0_eval.store.writes.lookups import campaign_protocol, last_scored

if TYPE_CHECKING:
    from evo0_eval.protocol.schema import Protocol
    from evo0_eval.scoring import Outcome


def record_outcome(
    session: Session,
    trial: m.Trial,
    outcome: Outcome,
    operator: str,
    started_at: datetime | None = None,
    ended_at: datetime | None = None,
    binding: str | None = None,
    artifact: str | None = None,
    *,
    reason: str | None = None,
    kind: str = "score",
    lease=None,
    protocol: Protocol | None = None,
    overshoot: bool = False,
    station: str | None = None,
) -> m.Outcome:
    """Append a new outcome version and make it current, durably, in one commit.
    `protocol` is the campaign's parsed protocol when the caller holds it (stage names).
    `overshoot`: the sim stores a trial that was already in flight when sequential stopping
    skipped its cell (stored and reported, never hidden), so `skipped` may become done.
    The outcome's `station` is the station lease's (several-station runs) or `station`."""
    storable(f"trial {trial.id}", notes=outcome.notes, operator=operator, reason=reason)
    if lease is not None:
        lease.check(session, f"trial {trial.id}")
    if kind == "score":
        _claim_pending(session, trial, (m.PENDING, m.SKIPPED) if overshoot else (m.PENDING,))
    else:
        _hold_scored(session, trial)
    version = _next_version(session, trial)
    row = m.Outcome(
        trial_id=trial.id,
        version=version,
        success=outcome.success,
        score=outcome.score,
        tags=list(outcome.tags),
        notes=outcome.notes,
        operator=operator,
        started_at=started_at,
        ended_at=ended_at,
        recorded_at=utcnow(),
        reason=reason,
        extra=dict(outcome.extra),
        station=getattr(lease, "station", None) or station,
        stages=[],  # set while new: set_current reads the stages it caches without a query
    )
    session.add(row)
    session.flush()
    if outcome.stages is not None:
        row.stages = _stage_rows(row, trial, outcome.stages, protocol)
    trial.status = m.DONE
    trial.set_current(row)
    if binding is not None:
        trial.binding = binding
    if artifact is not None:
        trial.artifact = artifact
    add_event(session, trial.campaign_id, trial.id, kind, operator, _outcome_payload(row, outcome))
    session.commit()
    return row


def _next_version(session: Session, trial: m.Trial) -> int:
    """The version a new outcome of `trial` takes: one past the highest stored."""
    top = session.scalar(select(func.max(m.Outcome.version)).where(m.Outcome.trial_id == trial.id))
    return (top or 0) + 1


def _stage_rows(
    row: m.Outcome, trial: m.Trial, stages: Sequence[bool], protocol: Protocol | None
) -> list[m.OutcomeStage]:
    """The outcome's stage rows, named from the cell's score spec (`protocol` when the caller
    holds it, else the campaign's pinned protocol parsed once here)."""
    names = _stage_names(protocol or campaign_protocol(trial.campaign), trial)
    return [
        m.OutcomeStage(outcome_id=row.id, position=i, stage=names[i], passed=p)
        for i, p in enumerate(stages)
    ]


def _outcome_payload(row: m.Outcome, outcome: Outcome) -> dict:
    """The `score`/`amend` event's payload: what the audit shows of this version."""
    return {
        "outcome_id": row.id,
        "version": row.version,
        "success": outcome.success,
        "score": outcome.score,
        "stages": list(outcome.stages or []),
        "reason": row.reason,
    }


def _claim_pending(
    session: Session, trial: m.Trial, open_statuses: tuple[str, ...] = (m.PENDING,)
) -> None:
    """Inside the write's transaction: a first score needs a trial that is still pending
    in the database (a double tap, a replayed POST or a second face of the campaign may
    have scored or invalidated it meanwhile); the guarded UPDATE makes that atomic."""
    _guard_status(session, trial, open_statuses, "not pending: it was scored or invalidated")


def _hold_scored(session: Session, trial: m.Trial) -> None:
    """An amend's guard, in its transaction: the trial is still scored (an undo elsewhere may
    have reopened it), and its row stays locked until commit, so two amends at once number
    their versions one after the other (PostgreSQL would otherwise read the same max)."""
    _guard_status(session, trial, (m.DONE,), "not scored: it was undone or invalidated")


def _guard_status(
    session: Session, trial: m.Trial, statuses: tuple[str, ...], refusal: str
) -> None:
    """Set the trial done only while its stored status is one of `statuses` (this takes its
    row lock until commit); otherwise roll back and refuse in one line."""
    res = session.execute(
        update(m.Trial)
        .where(m.Trial.id == trial.id, m.Trial.status.in_(statuses))
        .values(status=m.DONE)
        .execution_options(synchronize_session=False)
    )
    if res.rowcount == 1:  # type: ignore[attr-defined]  # an UPDATE gives a CursorResult
        return
    session.rollback()
    now = session.scalar(select(m.Trial.status).where(m.Trial.id == trial.id))
    raise UserError(f"trial {trial.id} is {now}, {refusal} meanwhile; nothing was written")


def amend(
    session: Session, trial: m.Trial, outcome: Outcome, reason: str, operator: str, lease=None
) -> m.Outcome:
    if trial.status != m.DONE:
        raise UserError(f"trial {trial.id} is {trial.status}; only scored trials can be amended")
    old = trial.outcome
    return record_outcome(
        session,
        trial,
        outcome,
        operator,
        old.started_at if old else None,
        old.ended_at if old else None,
        reason=reason,
        kind="amend",
        lease=lease,
        station=old.station if old else None,
    )


def undo_last(
    session: Session,
    campaign_id: int,
    operator: str,
    lease=None,
    *,
    station: str | None = None,
    cell: tuple | None = None,
) -> m.Trial | None:
    """Send the most recently scored trial back to pending (its outcome stays in the audit).
    A station (`station`, `cell`: see last_scored) reopens only its own, in its own cell."""
    if lease is not None:
        lease.check(session, "the undo")
    last = last_scored(session, campaign_id, station=station, cell=cell)
    if last is None:
        session.commit()
        return None
    add_event(session, campaign_id, last.id, "undo", operator, {"outcome_id": last.outcome_id})
    last.status = m.PENDING
    last.set_current(None)
    unfinish_if_pending(session, campaign_id, operator)
    session.commit()
    return last


def _stage_names(protocol: Protocol, trial: m.Trial) -> list[str]:
    try:
        return list(protocol.cell(CellKey.of(trial)).score.stage_names())
    except KeyError:
        raise UserError(f"trial {trial.id} names a cell the protocol does not have") from None
