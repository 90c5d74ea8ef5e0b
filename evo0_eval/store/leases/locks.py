"""One runner per campaign, as a lease.

A lock row names its holder and carries a random `token`. Taking the lock is one atomic
step: an INSERT that the primary key lets only one run win, or, for a lock left behind, an
UPDATE guarded by the token that was seen (compare-and-set), so two runs that saw the same
stale lock cannot both take it. The holder keeps the lease alive with a heartbeat thread
and with every outcome write (`Lease.check`, run first in the write's own transaction), so a
live holder is never taken over and a holder that lost its lease writes nothing.

Takeover rules: a lease that has expired (nobody refreshed it for `LEASE`) is free; a lock
whose process is gone (same host, same PID namespace, dead pid) is free at once. The PID is
only a shortcut where it means the holder's process: a container sharing the hostname, or
stations on other hosts (a shared PostgreSQL store), rely on the lease, which is why it is a
row with a heartbeat and not an advisory lock or a PID file. Every lease time is the
database's clock (`txn.db_now`), so hosts whose clocks disagree still agree on expiry.

One writer per cell, at every write: a plain run's `check` also proves that no station holds
a live claim on the campaign, and a station's (store/leases/claims.py) that no plain run's lease is
live, in the write's own transaction under the writers' lock (store/schema/txn.py). A run that
slept past its lease (a suspended laptop) while a station joined therefore writes nothing.
"""

from __future__ import annotations

import secrets
import threading
from datetime import timedelta

from sqlalchemy import delete, insert, select, update
from sqlalchemy.engine import Connection, Engine
from sqlalchemy.exc import IntegrityError, OperationalError
from sqlalchemy.orm import Session

from evo0_eval.errors import UserError
from evo0_eval.store.leases.holders import (
    HEARTBEAT_S,
    LEASE,
    holder_here,
    live_station_names,
    refuse_if_stations,
    takeover_allowed,
)
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.txn import db_now, lock_writers

_LOCKS = m.Lock.__table__


class LockLost(UserError):
    """The lease was taken over (or released) under a running holder."""


class Lease:
    """A held campaign lock. `check` (inside a write's transaction) and `refresh` extend it;
    use it as a context manager to run the heartbeat thread and release it at the end."""

    station: str | None = None  # outcomes.station: set by claims.StationLease only

    def __init__(
        self,
        engine: Engine | Connection,
        campaign_id: int,
        token: str,
        holder: str,
        length: timedelta = LEASE,
        heartbeat_s: float = HEARTBEAT_S,
    ):
        self.engine = engine
        self.campaign_id = campaign_id
        self.token = token
        self.holder = holder
        self.length = length
        self.heartbeat_s = heartbeat_s
        self.lost: str | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def check(self, session: Session, what: str) -> None:
        """Prove ownership as the first statement of the caller's write transaction (and
        extend the lease), and that no station holds a live claim on the campaign (one took
        cells while this run's lease had lapsed); else roll back and raise, so nothing is
        written. Under the writers' lock, so a station's check cannot interleave."""
        lock_writers(session)
        now = db_now(session)
        res = session.execute(
            update(_LOCKS)
            .where(_LOCKS.c.campaign_id == self.campaign_id, _LOCKS.c.token == self.token)
            .values(heartbeat=now, expires_at=now + self.length)
        )
        if res.rowcount == 1:  # type: ignore[attr-defined]  # an UPDATE gives a CursorResult
            names = live_station_names(session, self.campaign_id, now)
            if not names:
                return
            session.rollback()
            self.lost = (
                f"station(s) {', '.join(names)} hold cells of campaign "
                f"{self.campaign_id} (they joined while this run's lease had lapsed)"
            )
            raise LockLost(f"{self.lost}; nothing was written for {what}; this run stops")
        session.rollback()
        other = holder(session, self.campaign_id)
        who = (
            f"{other.holder} (pid {other.pid} on {other.host})"
            if other is not None
            else "nobody (it was released)"
        )
        self.lost = f"lost the lock on campaign {self.campaign_id} to {who}"
        raise LockLost(f"{self.lost}; nothing was written for {what}")

    def refresh(self) -> None:
        with Session(self.engine) as s:
            self.check(s, "the heartbeat")
            s.commit()

    def release(self) -> None:
        with Session(self.engine) as s:
            s.execute(
                delete(_LOCKS).where(
                    _LOCKS.c.campaign_id == self.campaign_id, _LOCKS.c.token == self.token
                )
            )
            s.commit()

    def start_heartbeat(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(
            target=self._beat, name=f"lease-{self.campaign_id}", daemon=True
        )
        self._thread.start()

    def stop_heartbeat(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    def _beat(self) -> None:
        while not self._stop.wait(self.heartbeat_s):
            try:
                self.refresh()
            except LockLost:
                return  # the next write says so, with the trial it refused
            except OperationalError:
                continue  # the DB is busy: the next beat (well inside the lease) tries again

    def __enter__(self) -> Lease:
        self.start_heartbeat()
        return self

    def __exit__(self, *exc) -> None:
        self.stop_heartbeat()
        self.release()


def acquire(session: Session, campaign_id: int, holder: str, *, length: timedelta = LEASE) -> Lease:
    """Take the campaign's lease in one atomic step, or raise a UserError naming who holds it
    (another run, or the stations of a several-station run: store/leases/claims.py). The step is a
    serialized write, so a station's claim (which takes the shared form of the same lock on
    PostgreSQL) and this lock can never both be taken."""
    from evo0_eval.store.schema.txn import serialized_write

    token = secrets.token_hex(16)
    try:
        with serialized_write(session):
            now = db_now(session)
            values = dict(
                holder=holder, **holder_here(), heartbeat=now, token=token, expires_at=now + length
            )
            refuse_if_stations(session, campaign_id, now)
            seen = _row(session, campaign_id)
            if seen is None:
                session.execute(insert(_LOCKS).values(campaign_id=campaign_id, **values))
            elif not takeover_allowed(seen, now):
                raise UserError(
                    f"campaign {campaign_id} is being run by {seen.holder} (pid {seen.pid} on "
                    f"{seen.host}, lease renewed {seen.heartbeat:%Y-%m-%d %H:%M:%S} UTC); "
                    f"a lease nobody renews is free after {int(length.total_seconds())} s"
                )
            elif (
                session.execute(
                    update(_LOCKS)
                    .where(_LOCKS.c.campaign_id == campaign_id, _LOCKS.c.token == seen.token)
                    .values(**values)
                ).rowcount  # type: ignore[attr-defined]  # (an UPDATE)
                != 1
            ):
                raise IntegrityError("lock taken meanwhile", None, Exception())
    except IntegrityError:
        session.rollback()
        _taken(session, campaign_id)
    return Lease(session.get_bind(), campaign_id, token, holder, length)


def _taken(session: Session, campaign_id: int):
    other = holder(session, campaign_id)
    who = f" ({other.holder}, pid {other.pid} on {other.host})" if other is not None else ""
    raise UserError(f"campaign {campaign_id} was just taken by another run{who}")


def _row(session: Session, campaign_id: int):
    return session.execute(select(_LOCKS).where(_LOCKS.c.campaign_id == campaign_id)).first()


def holder(session: Session, campaign_id: int):
    """The current lock row (holder, host, pid, heartbeat, token, expires_at) or None."""
    return _row(session, campaign_id)
