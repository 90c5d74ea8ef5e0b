"""Several stations on one campaign (store/leases/claims.py), on SQLite and a real PostgreSQL:
atomic cell claims under concurrent processes, task restriction, expiry back to the pool,
takeover refusal and the exclusion between a plain run and station runs."""

from __future__ import annotations

import multiprocessing as mp
import traceback
from datetime import timedelta

import pytest
from sqlalchemy import func, select, update

from evo0_eval.errors import UserError
from evo0_eval.protocol import load_protocol
from evo0_eval.scoring import Outcome
from evo0_eval.store.leases import claims, locks
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import invalidation, journal, lifecycle, lookups, outcome_versions
from tests.conftest import write

CTX = mp.get_context("fork")
STATIONS = 4
CELLS = """\
name: cells
version: 1
seed: 5
policies: {baseline: pi0, compare: [evo0]}
tasks:
"""


def cells_protocol(tmp_path, tasks: int = 8, trials: int = 2):
    body = "".join(
        f"  - {{id: t{i}, title: T{i}, instruction: go, trials: {trials}, "
        f'setup: "s {{initial}}"}}\n'
        for i in range(tasks)
    )
    return write(tmp_path / "cells.yaml", CELLS + body)


@pytest.fixture
def campaign(db_url, tmp_path):
    store = open_store(db_url)
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(cells_protocol(tmp_path)))
        cid = camp.id
    store.close()
    return db_url, cid


def _score_all(store, lease, who: str) -> list[tuple[str, int]]:
    """Score everything this station can get: (task, trial id) in the order scored."""
    done = []
    with store.session() as s:
        while (trial := lease.next_trial(s)) is not None:
            outcome_versions.record_outcome(
                s, trial, Outcome(success=trial.seq % 2 == 0), who, lease=lease
            )
            done.append((trial.task, trial.id))
    lease.release()
    return done


def _station_proc(db: str, cid: int, name: str, barrier, out) -> None:
    try:
        store = open_store(db)
        with store.session() as s:
            lease = claims.join(s, cid, name)
        barrier.wait(timeout=60)
        out.put(("ok", name, _score_all(store, lease, name)))
    except Exception:  # noqa: BLE001  any failure goes to the parent as data
        out.put(("crash", name, traceback.format_exc()))


def _run_stations(target, db: str, cid: int) -> list[tuple]:
    """STATIONS processes of `target` started together (a barrier); their ("ok", name,
    result) answers, after asserting that none crashed."""
    barrier, out = CTX.Barrier(STATIONS), CTX.Queue()
    procs = [
        CTX.Process(target=target, args=(db, cid, f"st{i}", barrier, out)) for i in range(STATIONS)
    ]
    for p in procs:
        p.start()
    results = [out.get(timeout=180) for _ in procs]
    for p in procs:
        p.join(timeout=60)
    crashes = [r for r in results if r[0] == "crash"]
    assert not crashes, crashes[0][2]
    return results


def test_concurrent_stations_claim_each_cell_once_and_score_each_trial_once(campaign):
    db, cid = campaign
    results = _run_stations(_station_proc, db, cid)
    cells_of = {name: {task for task, _ in done} for _, name, done in results}
    everyone = [t for cells in cells_of.values() for t in cells]
    assert sorted(everyone) == sorted(f"t{i}" for i in range(8))  # each cell one station
    scored = [tid for _, _, done in results for _, tid in done]
    assert len(scored) == len(set(scored)) == 32
    store = open_store(db)
    with store.session() as s:
        per_trial = s.execute(
            select(m.Outcome.trial_id, func.count(), func.min(m.Outcome.station)).group_by(
                m.Outcome.trial_id
            )
        ).all()
        assert len(per_trial) == 32 and all(n == 1 for _, n, _ in per_trial)
        owner = {tid: name for _, name, done in results for _, tid in done}
        assert all(owner[tid] == st for tid, _, st in per_trial)  # outcomes.station
        assert lookups.count_status(s, cid, m.PENDING) == 0
        assert claims.live_claims(s, cid) == []
        assert s.scalar(select(func.count()).select_from(m.CellClaim)) == 8
    store.close()


def test_claim_rows_are_made_once(campaign):
    db, cid = campaign
    store = open_store(db)
    with store.session() as s:
        assert claims.ensure_cells(s, cid) == 8
        assert claims.ensure_cells(s, cid) == 8
        firsts = s.scalars(select(m.CellClaim.first_seq).order_by(m.CellClaim.first_seq)).all()
        starts = s.execute(select(m.Trial.task, func.min(m.Trial.seq)).group_by(m.Trial.task)).all()
        assert firsts == sorted(first for _, first in starts)
    store.close()


def test_a_station_restricted_to_tasks_claims_only_those(campaign):
    db, cid = campaign
    store = open_store(db)
    with store.session() as s:
        lease = claims.join(s, cid, "north", tasks=("t3", "t5"))
    done = _score_all(store, lease, "north")
    assert {task for task, _ in done} == {"t3", "t5"} and len(done) == 8
    with store.session() as s:
        assert lookups.count_status(s, cid, m.PENDING) == 24
    store.close()


def _expire(store, cid: int) -> None:
    with store.session() as s:
        s.execute(
            update(m.CellClaim)
            .where(m.CellClaim.campaign_id == cid)
            .values(expires_at=journal.utcnow() - timedelta(seconds=1))
        )
        s.commit()


def test_an_expired_claim_returns_its_unscored_trials_to_the_pool(campaign):
    db, cid = campaign
    store = open_store(db)
    with store.session() as s:
        a = claims.join(s, cid, "a")
        first = a.next_trial(s)
        outcome_versions.record_outcome(s, first, Outcome(success=True), "a", lease=a)
        held = (a.claim.task, a.claim.condition, a.claim.level)
        _expire(store, cid)  # station a stopped renewing: as if 60 s passed
        b = claims.join(s, cid, "b")
        taken = b.next_trial(s)
        assert (taken.task, taken.condition, taken.level) == held and taken.id != first.id
        assert claims.station_rows(s, cid)[0]["station"] == "b"
        with pytest.raises(locks.LockLost, match=rf"station a lost cell {held[0]} to station b"):
            outcome_versions.record_outcome(
                s, lookups.get_trial(s, taken.id), Outcome(success=False), "a", lease=a
            )
        outcome_versions.record_outcome(
            s, lookups.get_trial(s, taken.id), Outcome(success=False), "b", lease=b
        )
        rows = s.execute(select(m.Outcome.trial_id, m.Outcome.station).order_by(m.Outcome.id)).all()
        assert rows == [(first.id, "a"), (taken.id, "b")]  # a wrote nothing after takeover
    store.close()


def test_an_expired_claim_nobody_took_refuses_the_write(campaign):
    db, cid = campaign
    store = open_store(db)
    with store.session() as s:
        a = claims.join(s, cid, "a")
        trial = a.next_trial(s)
        _expire(store, cid)
        with pytest.raises(locks.LockLost, match=f"let its claim on cell {trial.task} expire"):
            outcome_versions.record_outcome(s, trial, Outcome(success=True), "a", lease=a)
        assert s.scalar(select(func.count()).select_from(m.Outcome)) == 0
    store.close()


def test_a_dead_station_on_this_host_frees_its_cell_at_once(campaign):
    db, cid = campaign
    proc = CTX.Process(target=lambda: None)
    proc.start()
    proc.join()
    store = open_store(db)
    with store.session() as s:
        a = claims.join(s, cid, "a")
        held = a.next_trial(s).task
        s.execute(
            update(m.CellClaim).where(m.CellClaim.id == a.claim.id).values(pid=proc.pid)
        )  # the holder is gone; its lease has not expired
        s.commit()
        b = claims.join(s, cid, "b")
        assert b.next_trial(s).task == held
    store.close()


def test_a_plain_run_and_stations_exclude_each_other(campaign):
    db, cid = campaign
    store = open_store(db)
    with store.session() as s:
        a = claims.join(s, cid, "a")
        a.next_trial(s)  # a live claim on the first cell
        with pytest.raises(UserError, match=r"being run by station\(s\) a; join them"):
            locks.acquire(s, cid, "plain")
        a.release()
        lease = locks.acquire(s, cid, "plain")  # no live claim: the plain run may start
        with pytest.raises(UserError, match="being run without --station by plain"):
            claims.join(s, cid, "b")
        with pytest.raises(UserError, match="being run without --station by plain"):
            a.next_trial(s)  # a station that joined earlier cannot claim either
        lease.release()
        assert claims.join(s, cid, "b").next_trial(s) is not None
    store.close()


def test_undo_reopens_only_the_station_s_own_trial(campaign):
    db, cid = campaign
    store = open_store(db)
    with store.session() as s:
        a, b = claims.join(s, cid, "a"), claims.join(s, cid, "b")
        ta = a.next_trial(s)
        outcome_versions.record_outcome(s, ta, Outcome(success=True), "a", lease=a)
        tb = b.next_trial(s)
        outcome_versions.record_outcome(s, tb, Outcome(success=True), "b", lease=b)
        undone = outcome_versions.undo_last(s, cid, "a", lease=a, **a.cell_filter())
        assert undone.id == ta.id and lookups.get_trial(s, tb.id).status == m.DONE
    store.close()


def _invalidating_station(db: str, cid: int, name: str, barrier, out) -> None:
    try:
        store = open_store(db)
        with store.session() as s:
            lease = claims.join(s, cid, name)
            trial = lease.next_trial(s)
            barrier.wait(timeout=60)
            for _ in range(3):  # each invalidation shifts every later cell's seqs
                invalidation.invalidate(s, trial, "gripper fault", name, lease=lease)
                trial = lease.next_trial(s)
        lease.release()
        out.put(("ok", name, ""))
    except Exception:  # noqa: BLE001  any failure goes to the parent as data
        out.put(("crash", name, traceback.format_exc()))


def test_stations_invalidating_at_once_keep_cells_contiguous(campaign):
    db, cid = campaign
    _run_stations(_invalidating_station, db, cid)
    store = open_store(db)
    with store.session() as s:
        rows = s.execute(select(m.Trial.seq, m.Trial.task).order_by(m.Trial.seq)).all()
        assert [seq for seq, _ in rows] == list(range(rows[0][0], rows[0][0] + 32 + 12))
        order = [task for _, task in rows]
        runs = [t for i, t in enumerate(order) if i == 0 or order[i - 1] != t]
        assert len(runs) == len(set(runs)) == 8  # every cell still one contiguous run
        assert lookups.count_status(s, cid, m.INVALID) == 12
    store.close()


def test_the_heartbeat_renews_the_held_claim_and_is_idle_between_cells(campaign):
    db, cid = campaign
    store = open_store(db)
    with store.session() as s:
        a = claims.join(s, cid, "a", length=timedelta(seconds=600))
        a.refresh()  # no cell yet: nothing to renew, nothing raised
        a.next_trial(s)
        soon = journal.utcnow() + timedelta(seconds=5)
        s.execute(update(m.CellClaim).where(m.CellClaim.id == a.claim.id).values(expires_at=soon))
        s.commit()
        a.refresh()
        later = s.scalar(select(m.CellClaim.expires_at).where(m.CellClaim.id == a.claim.id))
        assert later > soon + timedelta(seconds=500)
    store.close()
