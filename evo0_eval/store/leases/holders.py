"""Who holds a campaign (the plain run's lock, store/leases/locks.py) or a cell (a station's claim,
store/leases/claims.py), and whether that hold is live: the rules both kinds of lease share, so each
side can check the other at every write without the two modules importing each other.

Live means not expired by the database's clock (the callers pass `txn.db_now`), or, where
the holder's PID means something, its process still running: only on this host and in this
PID namespace (the row records `pid_ns`; containers share hostnames), else by the lease alone.
"""

from __future__ import annotations

import functools
import os
import socket
import sys
from datetime import datetime, timedelta
from pathlib import Path

from sqlalchemy import select
from sqlalchemy.orm import Session

from evo0_eval.errors import UserError
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.txn import db_now

LEASE = timedelta(seconds=60)
HEARTBEAT_S = 15.0
_LOCKS = m.Lock.__table__
_CLAIMS = m.CellClaim.__table__
# Benches and tests only: a shorter claim lease (seconds), so a kill loop's restarts do not
# wait out the 60 s a real station gets. Not for production use.
LEASE_ENV = "EVO0_EVAL_CLAIM_LEASE_S"


def claim_length() -> timedelta:
    """The claim lease: LEASE (60 s), or $EVO0_EVAL_CLAIM_LEASE_S where a bench sets it."""
    raw = os.environ.get(LEASE_ENV, "")
    try:
        return timedelta(seconds=float(raw)) if raw else LEASE
    except ValueError:
        raise UserError(f"${LEASE_ENV} must be a number of seconds, not {raw!r}") from None


def alive(pid: int) -> bool:
    """Whether a process of this PID namespace runs (one we may not signal counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


@functools.cache
def pid_namespace() -> str | None:
    """Where this process's PID means this process: its PID namespace and the boot (a PID of
    another namespace, or of the last boot, names someone else). None where Linux cannot
    say (PIDs then prove nothing); elsewhere one value, as such systems have no PID
    namespaces."""
    try:
        ns = os.readlink("/proc/self/ns/pid")
    except OSError:
        return None if sys.platform.startswith("linux") else "no-pid-namespaces"
    try:
        boot = Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        boot = ""
    return f"{ns} {boot}"[:64]


def holder_here() -> dict:
    """The columns that say where a holder runs (host, pid, pid_ns), for this process."""
    return {"host": socket.gethostname(), "pid": os.getpid(), "pid_ns": pid_namespace()}


def dead_here(row) -> bool:
    """Whether a lock or claim row's holder is known to be gone: its PID is checked only on
    this host and in this PID namespace; any other holder is judged by its lease alone."""
    ns = getattr(row, "pid_ns", None)
    return (
        row.pid is not None
        and ns is not None
        and ns == pid_namespace()
        and row.host == socket.gethostname()
        and not alive(row.pid)
    )


def takeover_allowed(lock, now: datetime) -> bool:
    """Expired (by the database's clock `now`) anywhere, or left by a dead process here."""
    return lock.expires_at <= now or dead_here(lock)


def live_claims(session: Session, campaign_id: int, now: datetime | None = None) -> list:
    """Claims held now (station set, lease not expired by the database's clock), in
    execution order."""
    now = now or db_now(session)
    c = _CLAIMS.c
    return list(
        session.execute(
            select(_CLAIMS)
            .where(c.campaign_id == campaign_id, c.station.is_not(None), c.expires_at > now)
            .order_by(c.first_seq)
        )
    )


def refuse_if_stations(session: Session, campaign_id: int, now: datetime) -> None:
    """For a plain run taking the campaign lock (inside its transaction): one line while any
    station holds a live claim (a dead station's on this host does not count)."""
    names = live_station_names(session, campaign_id, now)
    if names:
        raise UserError(
            f"campaign {campaign_id} is being run by station(s) {', '.join(names)}; join them "
            f"with --station NAME, or wait until they stop (a claim nobody renews is free after "
            f"{int(claim_length().total_seconds())} s)"
        )


def live_station_names(session: Session, campaign_id: int, now: datetime) -> list[str]:
    """The stations holding a live claim on the campaign, sorted (a dead station's claim
    here does not count): what a plain run may neither start nor write beside."""
    return sorted({r.station for r in live_claims(session, campaign_id, now) if not dead_here(r)})


def live_plain_run(session: Session, campaign_id: int, now: datetime):
    """The campaign lock row while its lease is live (a plain run holds it), else None."""
    lock = session.execute(select(_LOCKS).where(_LOCKS.c.campaign_id == campaign_id)).first()
    return lock if lock is not None and not takeover_allowed(lock, now) else None


def plain_run_line(lock, campaign_id: int) -> str:
    """The refusal's first half when a plain run holds the campaign."""
    return (
        f"campaign {campaign_id} is being run without --station by {lock.holder} (pid "
        f"{lock.pid} on {lock.host})"
    )
