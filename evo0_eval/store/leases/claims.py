"""Several stations on one campaign: each station holds one CELL at a time, as a lease.

A `cell_claims` row per cell (created on a campaign's first station run) says which station
holds it; `station IS NULL` or a past `expires_at` means free. A station claims the free cell
with pending trials that comes first in execution order (`first_seq`), scores that cell's
pending trials, then releases it and claims the next in the same transaction.

Claiming is atomic: on PostgreSQL `SELECT ... FOR UPDATE SKIP LOCKED`, so stations never wait
on each other and no two take one row; on SQLite the whole claim is one `BEGIN IMMEDIATE`
transaction. A claim is a lease like the campaign lock's (store/leases/locks.py): `StationLease`
has the same `check`/`refresh` surface, so backends pass it as `lease=` unchanged, its
heartbeat pushes `expires_at` forward, and every write proves first, in its own transaction,
that the station still holds the cell (token match, not expired). A dead station's claim
expires (or is freed at once when its pid is gone on this host) and its unscored trials go
back to the pool. `first_seq` only orders the rows: an invalidation shifts later seqs but
never their order.

A plain run (no --station) and station runs exclude each other, when joining and at every
write: on PostgreSQL the campaign lock and a plain run's write checks are taken under the
exclusive advisory lock every serialized write uses, a claim and a station's write checks
under its shared form, so neither can miss the other's committed row. Claims expire by the
database's clock (`txn.db_now`), never a station's own, and a station's PID is trusted only
on its host in its PID namespace (`holders.dead_here`).
"""

from __future__ import annotations

import secrets
import socket
import threading
from datetime import datetime, timedelta
from typing import Any

from sqlalchemy import exists, func, insert, or_, select, update
from sqlalchemy.engine import Connection, Engine, Row
from sqlalchemy.orm import Session

from evo0_eval.errors import UserError
from evo0_eval.protocol.cellkey import CellKey
from evo0_eval.store.leases import holders
from evo0_eval.store.leases.holders import (
    HEARTBEAT_S,
    claim_length,
    dead_here,
    holder_here,
    live_plain_run,
    plain_run_line,
)
from evo0_eval.store.leases.locks import Lease, LockLost
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.txn import db_now, lock_writers, serialized_write

_CLAIMS = m.CellClaim.__table__
live_claims = holders.live_claims  # status and tests read the live claims here
_FREE = {
    "station": None,
    "token": None,
    "host": None,
    "pid": None,
    "pid_ns": None,
    "claimed_at": None,
    "expires_at": None,
}  # a released claim
_TRIALS = m.Trial.__table__


def cell_name(task: str, condition: str | None, level: str | None) -> str:
    parts = [task] + [p for p in (condition, level) if p is not None]
    if level is not None and level == condition:
        parts.pop()
    return "/".join(parts)


def ensure_cells(session: Session, campaign_id: int) -> int:
    """One claim row per cell of the campaign, written once (idempotent; simultaneous first
    station runs are serialized, and the unique (campaign, first_seq) index backs that)."""
    t = _TRIALS
    with serialized_write(session):
        have = (
            session.scalar(
                select(func.count())
                .select_from(_CLAIMS)
                .where(_CLAIMS.c.campaign_id == campaign_id)
            )
            or 0
        )
        if have:
            return have
        cells = session.execute(
            select(t.c.task, t.c.condition, t.c.level, func.min(t.c.seq))
            .where(t.c.campaign_id == campaign_id)
            .group_by(t.c.task, t.c.condition, t.c.level)
        ).all()
        rows = [
            dict(campaign_id=campaign_id, task=task, condition=cond, level=level, first_seq=first)
            for task, cond, level, first in cells
        ]
        if rows:
            session.execute(insert(_CLAIMS), rows)
        return len(rows)


def _refuse_plain_run(session: Session, campaign_id: int, now: datetime) -> None:
    if (lock := live_plain_run(session, campaign_id, now)) is not None:
        raise UserError(
            f"{plain_run_line(lock, campaign_id)}; stations can join once that run stops"
        )


def _pending_in_cell():
    t, c = _TRIALS.c, _CLAIMS.c
    return exists().where(
        t.campaign_id == c.campaign_id,
        t.task == c.task,
        t.condition.is_not_distinct_from(c.condition),
        t.level.is_not_distinct_from(c.level),
        t.status == m.PENDING,
    )


def _free_dead_here(session: Session, campaign_id: int, now: datetime) -> None:
    """Claims of stations whose process is gone on this host are free at once (the pid is
    only a shortcut on its own host, in its own PID namespace; elsewhere the lease expiry
    frees them)."""
    c = _CLAIMS.c
    here = session.execute(
        select(c.id, c.pid, c.pid_ns, c.host, c.token).where(
            c.campaign_id == campaign_id,
            c.station.is_not(None),
            c.expires_at > now,
            c.host == socket.gethostname(),
        )
    ).all()
    for row in here:
        if dead_here(row):  # guarded by the token seen: a station that just took the
            session.execute(
                update(_CLAIMS)
                .where(  # row keeps it
                    c.id == row.id, c.token == row.token
                )
                .values(expires_at=now)
            )


def claim_next(session: Session, lease: StationLease) -> object | None:
    """Release the cell `lease` holds and claim the next free one it may run, in one
    transaction; the claimed row, or None when no free cell with pending trials is left."""
    c = _CLAIMS.c
    with serialized_write(session, shared=True):
        now = db_now(session)
        _refuse_plain_run(session, lease.campaign_id, now)
        if lease.claim is not None:
            session.execute(
                update(_CLAIMS)
                .where(c.id == lease.claim.id, c.token == lease.token)
                .values(**_FREE)
            )
        _free_dead_here(session, lease.campaign_id, now)
        q = (
            select(_CLAIMS)
            .where(
                c.campaign_id == lease.campaign_id,
                or_(c.station.is_(None), c.expires_at <= now),
                _pending_in_cell(),
            )
            .order_by(c.first_seq)
            .limit(1)
        )
        if lease.tasks:
            q = q.where(c.task.in_(lease.tasks))
        if session.get_bind().dialect.name == "postgresql":
            q = q.with_for_update(skip_locked=True, of=_CLAIMS)
        row = session.execute(q).first()
        lease.claim = None
        if row is None:
            return None
        session.execute(
            update(_CLAIMS)
            .where(c.id == row.id)
            .values(
                station=lease.station,
                token=lease.token,
                **holder_here(),
                claimed_at=now,
                expires_at=now + lease.length,
            )
        )
        lease.claim = row
        return row


def next_in_cell(session: Session, claim) -> m.Trial | None:
    """The next pending trial of the claimed cell, in execution order."""
    t = m.Trial
    return session.scalars(
        select(t)
        .where(
            t.campaign_id == claim.campaign_id,
            t.task == claim.task,
            t.condition.is_not_distinct_from(claim.condition),
            t.level.is_not_distinct_from(claim.level),
            t.status == m.PENDING,
        )
        .order_by(t.seq)
        .limit(1)
    ).first()


def station_rows(session: Session, campaign_id: int) -> list[dict]:
    """`status`'s `stations`: who holds which cell and how many of its trials are pending.
    Cells and counts only: nothing about policies (blinded campaigns show the same)."""
    c, t = _CLAIMS.c, _TRIALS.c
    pending = (
        select(func.count())
        .where(
            t.campaign_id == c.campaign_id,
            t.task == c.task,
            t.condition.is_not_distinct_from(c.condition),
            t.level.is_not_distinct_from(c.level),
            t.status == m.PENDING,
        )
        .scalar_subquery()
    )
    rows = session.execute(
        select(c.station, c.host, c.task, c.condition, c.level, pending, c.expires_at)
        .where(c.campaign_id == campaign_id, c.station.is_not(None), c.expires_at > db_now(session))
        .order_by(c.station, c.first_seq)
    ).all()
    return [
        {
            "station": st,
            "host": host,
            "cell": {"task": task, "condition": cond, "level": level},
            "pending": n,
            "expires_at": exp.isoformat(timespec="seconds"),
        }
        for st, host, task, cond, level, n, exp in rows
    ]


class StationLease(Lease):
    """A station's hold on the cell it is running: the campaign lease's surface (`check` in a
    write's transaction, `refresh` from the heartbeat, a context manager), over a claim row.
    `claim` is the row held now (None between cells); the token names this station run."""

    def __init__(
        self,
        engine: Engine | Connection,
        campaign_id: int,
        station: str,
        tasks: tuple[str, ...] = (),
        length: timedelta | None = None,
        heartbeat_s: float = HEARTBEAT_S,
    ):
        length = length or claim_length()
        super().__init__(
            engine,
            campaign_id,
            secrets.token_hex(16),
            f"station {station}",
            length,
            min(heartbeat_s, length.total_seconds() / 4),
        )
        self.station = station
        self.tasks = tuple(tasks)
        self.claim: Row[Any] | None = None
        # The heartbeat never refreshes a claim the main thread is swapping for the next.
        self._mutex = threading.Lock()

    @property
    def cell(self) -> str:
        return (
            "-"
            if self.claim is None
            else cell_name(self.claim.task, self.claim.condition, self.claim.level)
        )

    def check(self, session: Session, what: str) -> None:
        """Prove, first in the write's transaction, that this station still holds its cell
        (token match, not expired by the database's clock) and that no plain run's lease is
        live, and extend the claim; else roll back and raise (the writers' lock, shared,
        keeps a plain run's check from interleaving)."""
        if self.claim is None:
            raise LockLost(
                f"station {self.station} holds no cell of campaign "
                f"{self.campaign_id}; nothing was written for {what}"
            )
        lock_writers(session, shared=True)
        now = db_now(session)
        c = _CLAIMS.c
        res = session.execute(
            update(_CLAIMS)
            .where(c.id == self.claim.id, c.token == self.token, c.expires_at > now)
            .values(expires_at=now + self.length)
        )
        if res.rowcount == 1:  # type: ignore[attr-defined]  # an UPDATE gives a CursorResult
            if (lock := live_plain_run(session, self.campaign_id, now)) is None:
                return
            session.rollback()
            self.lost = plain_run_line(lock, self.campaign_id)
            raise LockLost(f"{self.lost}; nothing was written for {what}; this station stops")
        session.rollback()
        row = session.execute(select(_CLAIMS).where(c.id == self.claim.id)).first()
        if row is not None and row.station is not None and row.token != self.token:
            why = f"lost cell {self.cell} to station {row.station} (pid {row.pid} on {row.host})"
        else:
            why = (
                f"let its claim on cell {self.cell} expire (not renewed for "
                f"{int(self.length.total_seconds())} s)"
            )
        self.lost = f"station {self.station} {why}"
        raise LockLost(f"{self.lost}; nothing was written for {what}; this station stops")

    def refresh(self) -> None:
        with self._mutex:
            if self.claim is not None:
                super().refresh()

    def release(self) -> None:
        """Free the held cell (its pending trials go back to the pool)."""
        if self.claim is None:
            return
        c = _CLAIMS.c
        with Session(self.engine) as s:
            s.execute(
                update(_CLAIMS).where(c.id == self.claim.id, c.token == self.token).values(**_FREE)
            )
            s.commit()
        self.claim = None

    def next_trial(self, session: Session) -> m.Trial | None:
        """The next trial this station scores: the held cell's next pending one, else the
        first pending trial of the next cell it claims; None when none is left for it."""
        if self.claim is not None and self.lost is None:
            trial = next_in_cell(session, self.claim)
            if trial is not None:
                return trial
        with self._mutex:
            while claim_next(session, self) is not None:
                trial = next_in_cell(session, self.claim)
                if trial is not None:
                    return trial
        return None

    def holds(self, trial: m.Trial) -> bool:
        """Whether `trial` is in the cell this station holds now."""
        cl = self.claim
        return cl is not None and CellKey.of(trial) == CellKey.of(cl)

    def cell_filter(self) -> dict:
        """What `undo` may reopen: this station's own scores in the cell it holds."""
        cl = self.claim
        return {
            "station": self.station,
            "cell": None if cl is None else CellKey.of(cl),
        }


def join(
    session: Session,
    campaign_id: int,
    station: str,
    tasks: tuple[str, ...] = (),
    length: timedelta | None = None,
) -> StationLease:
    """Start a station run: claim rows exist, no plain run holds the campaign (one line if
    one does); cells are claimed lazily by `StationLease.next_trial`."""
    if not station or len(station) > 64 or not station.isprintable():
        raise UserError("a station name is 1 to 64 printable characters", location="--station")
    ensure_cells(session, campaign_id)
    _refuse_plain_run(session, campaign_id, db_now(session))
    return StationLease(session.get_bind(), campaign_id, station, tasks, length)


def finish(session: Session, campaign: m.Campaign, operator: str) -> None:
    """Mark the campaign finished once nothing is pending, as one serialized write: the
    stations that drain last at the same moment write one `finished` event between them."""
    from evo0_eval.store.writes.lifecycle import mark_finished

    with serialized_write(session):
        session.refresh(campaign)
        mark_finished(session, campaign, operator)
