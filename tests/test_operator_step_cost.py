"""The operator step's cost does not grow with the campaign (issue 20 item 7): the terminal
face's trial (current, progress, start, fault, record) runs the same SQL statements at trial
5 and at trial 150, and SQLite executes about the same number of VM instructions for them
(sqlite3's progress handler counts them), so no read visits every trial or event so far.
Work counted, never timed."""

from __future__ import annotations

from pathlib import Path

from sqlalchemy import event

from evo0_eval.campaign import open_campaign
from evo0_eval.protocol import load_protocol
from evo0_eval.scoring import Outcome
from evo0_eval.service import OperatorService
from evo0_eval.store.schema.db import open_store
from tests.conftest import write

PROTO = """\
name: cost
version: 1
policies: {baseline: a, compare: [b]}
tasks:
  - {id: t, title: T, instruction: go, trials: 100}
"""
STEP = 100  # VM instructions per progress callback


def _trial_costs(tmp_path: Path, at: set[int]) -> dict[int, tuple[list[str], int]]:
    """(statements, VM instructions / STEP) of each trial in `at`, scored in plan order."""
    store = open_store(str(tmp_path / "t.db"))
    camp = open_campaign(store, load_protocol(write(tmp_path / "p.yaml", PROTO)))
    svc = OperatorService(store, camp.id, "ann", protocol=camp.protocol)
    stmts: list[str] = []
    steps = [0]

    def tick() -> int:
        steps[0] += 1
        return 0

    store.engine.dispose()  # every connection from here on counts its instructions
    event.listen(store.engine, "connect", lambda dbapi, _: dbapi.set_progress_handler(tick, STEP))
    event.listen(store.engine, "before_cursor_execute", lambda _c, _k, st, *a: stmts.append(st))
    out = {}
    try:
        for i in range(max(at) + 1):
            stmts.clear()
            steps[0] = 0
            trial = svc.current()
            assert trial is not None
            svc.progress(trial)
            svc.start(trial.id)
            assert svc.fault(trial.id) is None
            svc.record(trial.id, Outcome(success=i % 3 != 0))
            if i in at:
                out[i] = (list(stmts), steps[0])
    finally:
        store.close()
    return out


def test_operator_step_costs_the_same_at_trial_5_and_150(tmp_path):
    costs = _trial_costs(tmp_path, {5, 150})
    (early, early_steps), (late, late_steps) = costs[5], costs[150]
    assert late == early  # the same statements, none repeated more as the campaign runs
    # 145 trials later (290 more events): an O(n) read would add thousands of instructions
    assert late_steps <= early_steps * 1.2 + 5, (early_steps, late_steps)


def test_a_start_commits_unsynced_and_the_score_after_it_synced(tmp_path):
    """The start mark needs no flush to disk of its own (txn.unsynced): the score's synced
    commit carries it; every other commit, the score's first, stays synchronous=FULL."""
    store = open_store(str(tmp_path / "t.db"))
    camp = open_campaign(store, load_protocol(write(tmp_path / "p.yaml", PROTO)))
    svc = OperatorService(store, camp.id, "ann", protocol=camp.protocol)
    levels: list[tuple[str, int]] = []

    def level(conn, what: str) -> None:
        raw = conn.connection.dbapi_connection
        levels.append((what, raw.execute("PRAGMA synchronous").fetchone()[0]))

    try:
        for _ in range(2):
            trial = svc.current()
            assert trial is not None
            event.listen(store.engine, "commit", lambda c: level(c, "start"), once=True)
            svc.start(trial.id)
            event.listen(store.engine, "commit", lambda c: level(c, "score"), once=True)
            svc.record(trial.id, Outcome(success=True))
        with store.engine.connect() as conn:
            after = conn.exec_driver_sql("PRAGMA synchronous").scalar()
    finally:
        store.close()
    assert levels == [("start", 1), ("score", 2)] * 2  # 1 NORMAL, 2 FULL
    assert after == 2
