"""One runner per campaign. A lock row names its holder; a lock left by a process that is
gone (same host, dead pid, or a stale heartbeat from elsewhere) is taken over."""

from __future__ import annotations

import os
import socket
from datetime import timedelta

from sqlalchemy import delete, select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from evo0_eval.errors import UserError
from evo0_eval.store import models as m
from evo0_eval.store.repo import utcnow

STALE_AFTER = timedelta(minutes=30)


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _is_stale(lock: m.Lock) -> bool:
    if lock.host == socket.gethostname():
        return not _alive(lock.pid) or lock.pid == os.getpid()
    return utcnow() - lock.heartbeat > STALE_AFTER


def acquire(session: Session, campaign_id: int, holder: str) -> None:
    """Take the campaign's lock or raise a UserError naming who holds it."""
    existing = session.get(m.Lock, campaign_id)
    if existing is not None:
        if not _is_stale(existing):
            raise UserError(
                f"campaign {campaign_id} is being run by {existing.holder} "
                f"(pid {existing.pid} on {existing.host}, since {existing.heartbeat:%Y-%m-%d %H:%M} UTC)")
        session.delete(existing)
        session.flush()
    session.add(m.Lock(campaign_id=campaign_id, holder=holder, host=socket.gethostname(),
                       pid=os.getpid(), heartbeat=utcnow()))
    try:
        session.commit()
    except IntegrityError:
        session.rollback()
        raise UserError(f"campaign {campaign_id} was just taken by another run") from None


def release(session: Session, campaign_id: int) -> None:
    session.execute(delete(m.Lock).where(m.Lock.campaign_id == campaign_id,
                                         m.Lock.pid == os.getpid(),
                                         m.Lock.host == socket.gethostname()))
    session.commit()


def holder(session: Session, campaign_id: int) -> m.Lock | None:
    return session.scalars(select(m.Lock).where(m.Lock.campaign_id == campaign_id)).first()
