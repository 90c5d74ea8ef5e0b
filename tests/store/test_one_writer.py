"""One writer per cell, checked at every write (issue 26, item 2), on SQLite and a real
PostgreSQL: a plain run that slept past its lease while a station joined writes nothing, a
station writes nothing while a plain run's lease is live, host clocks that run fast open no
window (leases are judged by the database's clock), and a PID is trusted only in the PID
namespace that recorded it."""

from __future__ import annotations

import socket
from datetime import timedelta

import pytest
from sqlalchemy import func, select, text

from evo0_eval.errors import UserError
from evo0_eval.protocol import load_protocol
from evo0_eval.scoring import Outcome
from evo0_eval.store.leases import claims, holders, locks
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.schema.txn import db_now
from evo0_eval.store.writes import (
    invalidation,
    journal,
    lifecycle,
    lookups,
    outcome_versions,
    rollouts,
)
from tests.conftest import write

CELLS = """\
name: cells
version: 1
seed: 5
policies: {baseline: pi0, compare: [evo0]}
tasks:
  - {id: t0, title: T0, instruction: go, trials: 2, setup: "s {initial}"}
  - {id: t1, title: T1, instruction: go, trials: 2, setup: "s {initial}"}
"""
DEAD_PID = 2**22 + 12345  # above any pid_max default: no such process


@pytest.fixture
def store(db_url, tmp_path):
    st = open_store(db_url)
    with st.session() as s:
        lifecycle.create_campaign(s, load_protocol(write(tmp_path / "cells.yaml", CELLS)))
    yield st
    st.close()


def _outcomes(s) -> int:
    return s.scalar(select(func.count()).select_from(m.Outcome))


def _lapse_the_lock(s) -> None:
    """As if the plain run's host slept (a suspended laptop) for longer than its lease."""
    s.execute(text("UPDATE locks SET expires_at = '2000-01-01 00:00:00'"))
    s.commit()


@pytest.fixture
def fast_clock(monkeypatch):
    """Call it to set this host's clock 120 s ahead of the database's (and of every other
    host's) from then on."""
    real = journal.utcnow

    def fast():
        return real() + timedelta(seconds=120)

    def start() -> None:
        for mod in (journal, lifecycle, outcome_versions, claims, locks):
            monkeypatch.setattr(mod, "utcnow", fast, raising=False)

    return start


def test_a_plain_run_that_slept_past_its_lease_writes_nothing_into_a_station_cell(store):
    with store.session() as s:
        plain = locks.acquire(s, 1, "ann")
        _lapse_the_lock(s)
        station = claims.join(s, 1, "north")
        trial = station.next_trial(s)  # north now holds the trial's cell
        with pytest.raises(
            locks.LockLost,
            match=r"station\(s\) north hold cells of campaign 1"
            rf".*nothing was written for trial {trial.id}; this run stops",
        ):
            outcome_versions.record_outcome(s, trial, Outcome(success=True), "ann", lease=plain)
        with pytest.raises(locks.LockLost):
            rollouts.start_trial(s, lookups.get_trial(s, trial.id), "ann", lease=plain)
        with pytest.raises(locks.LockLost):
            plain.refresh()  # the heartbeat does not revive the lapsed lease either
        assert _outcomes(s) == 0
        assert locks.holder(s, 1).expires_at < db_now(s)  # still lapsed: north keeps going
        outcome_versions.record_outcome(
            s, lookups.get_trial(s, trial.id), Outcome(success=False), "north", lease=station
        )
        assert s.scalar(select(m.Outcome.station)) == "north"


def test_a_station_writes_nothing_while_a_plain_lease_is_live(store):
    with store.session() as s:
        station = claims.join(s, 1, "north")
        trial = station.next_trial(s)
        now = db_now(s)  # a plain run got the lock in (say, past a clock that lied)
        s.add(
            m.Lock(
                campaign_id=1,
                holder="ann",
                host="laptop",
                pid=1,
                heartbeat=now,
                token="t" * 32,
                expires_at=now + timedelta(seconds=60),
            )
        )
        s.commit()
        with pytest.raises(
            locks.LockLost,
            match="campaign 1 is being run without --station by "
            rf"ann \(pid 1 on laptop\); nothing was written for trial {trial.id}; "
            "this station stops",
        ):
            outcome_versions.record_outcome(s, trial, Outcome(success=True), "north", lease=station)
        with pytest.raises(locks.LockLost):
            invalidation.invalidate(
                s, lookups.get_trial(s, trial.id), "fault", "north", lease=station
            )
        assert _outcomes(s) == 0
        assert lookups.get_trial(s, trial.id).status == m.PENDING


def test_a_station_with_a_fast_clock_cannot_join_a_live_plain_run(store, fast_clock):
    with store.session() as s:
        locks.acquire(s, 1, "ann")  # its lease: 60 s, on a host whose clock is right
    fast_clock()  # the station's host
    with store.session() as s, pytest.raises(UserError, match="being run without --station"):
        lease = claims.join(s, 1, "fast")
        trial = lease.next_trial(s)
        outcome_versions.record_outcome(s, trial, Outcome(success=True), "fast", lease=lease)
    with store.session() as s:
        assert _outcomes(s) == 0
        assert claims.live_claims(s, 1) == []


def test_a_plain_run_with_a_fast_clock_cannot_start_beside_a_station(store, fast_clock):
    with store.session() as s:
        station = claims.join(s, 1, "north")
        station.next_trial(s)
        fast_clock()  # the plain run's host
        with pytest.raises(UserError, match=r"being run by station\(s\) north"):
            locks.acquire(s, 1, "fast")


def test_leases_are_stamped_with_the_database_clock(store, fast_clock):
    right = journal.utcnow()
    fast_clock()
    with store.session() as s:
        locks.acquire(s, 1, "ann")
        ahead = locks.holder(s, 1).expires_at - right
        assert ahead < locks.LEASE + timedelta(seconds=60)  # not LEASE + the host's 120 s
        s.execute(text("DELETE FROM locks"))
        s.commit()
        station = claims.join(s, 1, "north")
        station.next_trial(s)
        held = claims.live_claims(s, 1)[0].expires_at
        assert held - right < station.length + timedelta(seconds=60)


def test_the_holder_records_its_pid_namespace(store):
    with store.session() as s:
        locks.acquire(s, 1, "ann")
        assert locks.holder(s, 1).pid_ns == holders.pid_namespace()
    assert holders.pid_namespace() is not None  # Linux (the CI) can tell


def test_a_dead_pid_in_another_pid_namespace_does_not_free_a_live_lock(store):
    """The same hostname in another container: its PID says nothing here, so the lock is
    free only when its lease runs out."""
    with store.session() as s:
        now = db_now(s)
        s.add(
            m.Lock(
                campaign_id=1,
                holder="ann",
                host=socket.gethostname(),
                pid=DEAD_PID,
                heartbeat=now,
                token="t" * 32,
                expires_at=now + timedelta(seconds=60),
                pid_ns="pid:[4026532999] another-container",
            )
        )
        s.commit()
        with pytest.raises(UserError, match="being run by ann"):
            locks.acquire(s, 1, "bob")
        s.execute(text("UPDATE locks SET pid_ns = NULL"))  # a row that names no namespace
        s.commit()
        with pytest.raises(UserError, match="being run by ann"):
            locks.acquire(s, 1, "bob")
        s.execute(text("UPDATE locks SET pid_ns = :ns"), {"ns": holders.pid_namespace()})
        s.commit()
        assert locks.acquire(s, 1, "bob").holder == "bob"  # this namespace: dead, free


def test_a_dead_station_in_another_pid_namespace_still_holds_its_cell(store):
    with store.session() as s:
        station = claims.join(s, 1, "north")
        held = station.next_trial(s).task
        s.execute(
            text(
                "UPDATE cell_claims SET pid = :p, pid_ns = 'pid:[4026532999] other' "
                "WHERE station IS NOT NULL"
            ),
            {"p": DEAD_PID},
        )
        s.commit()
        with pytest.raises(UserError, match=r"being run by station\(s\) north"):
            locks.acquire(s, 1, "plain")
        other = claims.join(s, 1, "south")
        assert other.next_trial(s).task != held  # north's cell was not freed
