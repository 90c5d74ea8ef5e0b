"""Many processes racing for one campaign: exactly one takes a stale lock, no trial gets
outcomes from two holders, and simultaneous first runs make exactly one campaign."""

from __future__ import annotations

import multiprocessing as mp
import traceback
from datetime import timedelta

import pytest
from sqlalchemy import func, select

from evo0_eval.errors import UserError
from evo0_eval.protocol import load_protocol
from evo0_eval.scoring import Outcome
from evo0_eval.store.leases import locks
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import journal, lifecycle, lookups, outcome_versions

RACERS = 12
CTX = mp.get_context("fork")


def _take_and_score(db: str, campaign_id: int, trial_id: int, me: str, barrier, out) -> None:
    try:
        store = open_store(db)
        with store.session() as s:
            barrier.wait(timeout=60)
            try:
                lease = locks.acquire(s, campaign_id, me)
            except UserError as exc:
                out.put(("lost", me, str(exc)))
                return
            outcome_versions.record_outcome(
                s, lookups.get_trial(s, trial_id), Outcome(score=1), me, lease=lease
            )
            out.put(("won", me, ""))  # the lease is kept: this process dies holding it
    except Exception:  # noqa: BLE001  any failure goes to the parent as data
        out.put(("crash", me, traceback.format_exc()))


def _open_first_run(db: str, path: str, me: str, barrier, out) -> None:
    from evo0_eval.campaign import open_campaign

    try:
        store = open_store(db)
        loaded = load_protocol(path)
        barrier.wait(timeout=60)
        camp = open_campaign(store, loaded, operator=me)
        out.put(("ok", camp.id, camp.created))
    except Exception:  # noqa: BLE001  any failure goes to the parent as data
        out.put(("crash", me, traceback.format_exc()))


def _race(target, args_for) -> list[tuple]:
    barrier, out = CTX.Barrier(RACERS), CTX.Queue()
    procs = [CTX.Process(target=target, args=(*args_for(i), barrier, out)) for i in range(RACERS)]
    for p in procs:
        p.start()
    results = [out.get(timeout=120) for _ in procs]
    for p in procs:
        p.join(timeout=60)  # reaped: a finished racer's pid is dead for the next round
        assert p.exitcode == 0
    crashes = [r for r in results if r[0] == "crash"]
    assert not crashes, crashes[0][2]
    return results


@pytest.fixture
def campaign_db(db_url, small_protocol):
    db = db_url
    store = open_store(db)
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(small_protocol))
        trials = [t.id for t in lookups.pending_trials(s, camp.id)]
        # A lock left by a holder on another host that stopped renewing it: free to take.
        now = journal.utcnow()
        s.add(
            m.Lock(
                campaign_id=camp.id,
                holder="gone",
                host="elsewhere",
                pid=1,
                heartbeat=now,
                token="x" * 32,
                expires_at=now - timedelta(seconds=1),
            )
        )
        s.commit()
    store.close()
    return db, camp.id, trials


def test_many_takers_of_a_stale_lock_exactly_one_wins(campaign_db):
    db, cid, trials = campaign_db
    for rnd in range(3):  # round 0: an expired lease; then: the dead winner's lock
        results = _race(_take_and_score, lambda i: (db, cid, trials[rnd], f"r{rnd}p{i}"))  # noqa: B023  run in this iteration
        winners = [r[1] for r in results if r[0] == "won"]
        assert len(winners) == 1, results
        assert all(
            ("being run by" in r[2] or "just taken" in r[2]) for r in results if r[0] == "lost"
        )
        store = open_store(db)
        with store.session() as s:
            assert locks.holder(s, cid).holder == winners[0]
            for trial_id in trials[: rnd + 1]:
                who = s.execute(
                    select(m.Outcome.operator).where(m.Outcome.trial_id == trial_id)
                ).all()
                assert len(who) == 1, who
                assert (
                    s.scalar(
                        select(func.count())
                        .select_from(m.Event)
                        .where(m.Event.trial_id == trial_id, m.Event.kind == "score")
                    )
                    == 1
                )
        store.close()


def test_simultaneous_first_runs_make_exactly_one_campaign(db_url, small_protocol):
    """On PostgreSQL the serialised creation is txn.serialized_write's advisory lock."""
    db = db_url
    open_store(db).close()  # the schema exists; the race is about the campaign
    results = _race(_open_first_run, lambda i: (db, str(small_protocol), f"p{i}"))
    ids = {r[1] for r in results}
    assert len(ids) == 1 and sum(1 for r in results if r[2]) == 1, results
    store = open_store(db)
    with store.session() as s:
        assert s.scalar(select(func.count()).select_from(m.Campaign)) == 1
        assert s.scalar(select(func.count()).select_from(m.Trial)) == 12
    store.close()
