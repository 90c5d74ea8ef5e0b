"""Invalidating a trial: a hardware fault, reset error or dead server is not a policy
failure, so the trial is marked invalid and a replacement with the same cell, initial
condition and policy is inserted at the end of its own cell, moving later trials down.

Kept apart from the outcome versions because it reorders the plan itself (seq shifts under
the writers' lock), which no score or amend does.
"""

from __future__ import annotations

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.txn import lock_writers
from evo0_eval.store.writes.journal import add_event, storable


def invalidate(session: Session, trial: m.Trial, reason: str, operator: str, lease=None) -> m.Trial:
    """Mark a trial invalid (hardware fault, reset error, dead server: not a policy failure)
    and insert a replacement with the same cell, initial condition and policy at the END OF
    ITS OWN CELL: later trials move down one seq in the same transaction, so cells stay
    together (re-staging a disturbance costs the operator minutes)."""
    storable(f"trial {trial.id}", reason=reason, operator=operator)
    # Stations invalidate side by side: one seq shift at a time, from a fresh max(seq). The
    # exclusive lock comes before the lease check, which takes the shared form: taken the
    # other way round, two stations would each wait for the other's shared hold.
    lock_writers(session)
    if lease is not None:
        lease.check(session, f"trial {trial.id}")
    from evo0_eval.schedule.planner import replacement_code

    camp = trial.campaign
    used = set(session.scalars(select(m.Trial.code).where(m.Trial.campaign_id == camp.id)))
    last = session.scalar(
        select(func.max(m.Trial.seq)).where(
            m.Trial.campaign_id == camp.id,
            m.Trial.task == trial.task,
            _same(m.Trial.condition, trial.condition),
            _same(m.Trial.level, trial.level),
        )
    )
    seq = (trial.seq if last is None else last) + 1
    _shift_after(session, camp.id, seq - 1)
    repl = m.Trial(
        campaign_id=camp.id,
        seq=seq,
        task=trial.task,
        condition=trial.condition,
        level=trial.level,
        initial=trial.initial,
        initial_index=trial.initial_index,
        policy=trial.policy,
        code=replacement_code(camp.seed, used, seq, camp.code_secret),
        pair=trial.pair,
        status=m.PENDING,
        replaces_id=trial.id,
    )
    trial.status = m.INVALID
    trial.invalid_reason = reason
    session.add(repl)
    session.flush()
    add_event(
        session,
        camp.id,
        trial.id,
        "invalidate",
        operator,
        {"reason": reason, "replacement": repl.id, "seq": seq},
    )
    session.commit()
    return repl


def _same(column, value):
    return column.is_(None) if value is None else column == value


def _shift_after(session: Session, campaign_id: int, seq: int) -> None:
    """seq += 1 for every trial after `seq`, in two steps through negative values: the unique
    (campaign_id, seq) index is checked per row, so a one-step shift could collide."""
    t = m.Trial.__table__
    after = (t.c.campaign_id == campaign_id) & (t.c.seq > seq)
    session.execute(t.update().where(after).values(seq=-t.c.seq - 2))
    session.execute(
        t.update().where((t.c.campaign_id == campaign_id) & (t.c.seq < 0)).values(seq=-t.c.seq - 1)
    )
    session.expire_all()  # loaded Trial objects must not keep their old seq
