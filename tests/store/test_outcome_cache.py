"""Migrations 0006 and 0007: each trial caches its current outcome's success, score, operator,
times, tags and stages (the report reads trials alone). Every writer must keep the cache exact: score,
amend, undo, invalidate, import, and the migrations' own backfill of an older database."""

from __future__ import annotations

import json
from datetime import datetime

import pytest
from sqlalchemy import Text, cast, func, select, text

from evo0_eval.protocol import load_protocol
from evo0_eval.scoring import Outcome
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import alembic_config, open_store
from evo0_eval.store.writes import invalidation, lifecycle, lookups, outcome_versions
from evo0_eval.store.writes.bulk import insert_campaign
from evo0_eval.transfer.importer import validate_file
from tests.conftest import PROTOCOLS, db_connect, write

CACHED = ("success", "score", "operator", "started_at", "ended_at")
STAGES_CACHED = [
    '[["picked_correct",true],["placed",false]]',  # scored
    '[["picked_correct",false],["placed",false]]',  # amended
    '[["picked_correct",true],["placed",false]]',  # imported
    '[["picked_correct",true],["placed",true]]',
]


def _mismatches(store) -> tuple[int, list]:
    """(trials checked, trials whose cache differs from their current outcome). The tags
    cache is the JSON text of the outcome's tags as stored, the stages cache its stage
    results as `stages_text` writes them; both NULL when there are none."""
    with store.session() as s:
        t, o, st = m.Trial, m.Outcome, m.OutcomeStage
        rows = s.execute(
            select(
                t.id,
                t.outcome_id,
                *(getattr(t, c) for c in CACHED),
                *(getattr(o, c) for c in CACHED),
                t.tags.label("cached"),
                cast(o.tags, Text).label("text"),
                o.tags.label("listed"),
                t.stages,
            ).outerjoin(o, o.id == t.outcome_id)
        ).all()
        staged: dict[int, list] = {}
        for oid, stage, passed in s.execute(
            select(st.outcome_id, st.stage, st.passed).order_by(st.outcome_id, st.position)
        ):
            staged.setdefault(oid, []).append((stage, passed))
    bad = [
        r
        for r in rows
        if tuple(r[2:7]) != tuple(r[7:12])
        or r[12] != (r[13] if r[14] else None)
        or (r[12] is not None and json.loads(r[12]) != r[14])
        or r[15] != m.stages_text(staged.get(r[1]))
    ]
    return len(rows), bad


def _write_everything(store, small_protocol, tmp_path) -> None:
    at = datetime(2026, 1, 2, 3, 4, 5, 678)
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(small_protocol))
        a, b, c, d = lookups.pending_trials(s, camp.id)[:4]
        outcome_versions.record_outcome(s, a, Outcome(score=3, tags=("no_grasp",)), "ann", at, at)
        outcome_versions.amend(
            s, a, Outcome(score=1), "misread ring", "bob"
        )  # the amend drops the tag
        outcome_versions.record_outcome(s, b, Outcome(score=2, tags=("dropped", "no_grasp")), "ann")
        outcome_versions.record_outcome(
            s, c, Outcome(score=5, tags=("dropped",)), "carl", started_at=at
        )
        assert outcome_versions.undo_last(s, camp.id, "carl").id == c.id
        invalidation.invalidate(s, b, "gripper fault", "ann")
        outcome_versions.record_outcome(
            s, d, Outcome(score=0, tags=("no_grasp",)), "dora", ended_at=at
        )
        e = lookups.pending_trials(s, camp.id)[4]
        outcome_versions.record_outcome(s, e, Outcome(score=0), "dora")
        outcome_versions.amend(s, e, Outcome(score=0, tags=("dropped",)), "forgot the tag", "dora")
        f, g = [x for x in lookups.pending_trials(s, camp.id) if x.condition == "distractor"]
        outcome_versions.record_outcome(s, f, Outcome(success=True, stages=(True, True)), "gus")
        assert (
            outcome_versions.undo_last(s, camp.id, "gus").id == f.id
        )  # its stages leave the cache
        outcome_versions.record_outcome(s, f, Outcome(success=False, stages=(True, False)), "gus")
        outcome_versions.record_outcome(s, g, Outcome(success=True, stages=(True, True)), "gus")
        outcome_versions.amend(
            s, g, Outcome(success=False, stages=(False, False)), "dropped it", "gus"
        )
    f = write(
        tmp_path / "in.csv",
        "task,policy,success,operator,started_at,ended_at,status,tags\n"
        "peg_in_hole,pi0,y,eve,2026-01-01T10:00:00+02:00,2026-01-01T10:01:00.5,,\n"
        'peg_in_hole,evo0,n,,,,,"dropped,no_grasp"\n'
        "peg_in_hole,pi0,,,,,pending,\n"
        "peg_in_hole,evo0,y,fay,,,invalid,collision\n",
    )
    staged = write(
        tmp_path / "staged.csv",
        "task,condition,level,policy,success,stages\n"
        'pick,distractor,distractor,pi0,n,"picked_correct=y,placed=n"\n'
        'pick,distractor,distractor,evo0,y,"picked_correct=y,placed=y"\n'
        "pick,base,base,evo0,y,\n",
    )
    for path, loaded in (
        (f, load_protocol(PROTOCOLS / "realworld.yaml")),
        (staged, load_protocol(small_protocol)),
    ):
        with store.session() as s:
            insert_campaign(s, loaded, validate_file(path, loaded.protocol), source=str(path))


def test_every_writer_keeps_the_cache_exact(db_url, small_protocol, tmp_path):
    store = open_store(db_url)
    try:
        _write_everything(store, small_protocol, tmp_path)
        checked, bad = _mismatches(store)
        assert checked > 8 and bad == []
        with store.session() as s:  # the undone trial has no current outcome: all NULL
            t = m.Trial
            undone = s.execute(
                select(*(getattr(t, c) for c in CACHED)).where(
                    t.operator.is_(None), t.outcome_id.is_(None), t.status == m.PENDING
                )
            ).all()
            assert undone and all(v is None for row in undone for v in row)
            amended = s.scalar(select(t).where(t.operator == "bob"))
            assert (amended.score, amended.started_at) == (1, datetime(2026, 1, 2, 3, 4, 5, 678))
            imported = s.scalar(select(t).where(t.operator == "eve"))
            assert imported.success is True and imported.started_at == datetime(2026, 1, 1, 8)
            tagged = sorted(
                json.loads(x) for x in s.scalars(select(t.tags).where(t.tags.is_not(None)))
            )  # the undone trial's tag went with its outcome
            assert tagged == [
                ["collision"],
                ["dropped"],
                ["dropped", "no_grasp"],
                ["dropped", "no_grasp"],
                ["no_grasp"],
            ]
            assert s.scalar(select(t.tags).where(t.operator == "bob")) is None
            assert sorted(s.scalars(select(t.stages).where(t.stages.is_not(None)))) == sorted(
                STAGES_CACHED
            )
            if db_url.startswith("postgresql"):
                return
            assert s.connection().exec_driver_sql("PRAGMA foreign_key_check").all() == []
    finally:
        store.close()


@pytest.mark.parametrize("older", ["0005", "0006"])
def test_migration_backfills_an_older_database(db_url, small_protocol, tmp_path, older):
    store = open_store(db_url)
    _write_everything(store, small_protocol, tmp_path)
    store.close()
    from alembic import command

    with db_connect(db_url) as conn, conn.begin():
        command.downgrade(alembic_config(conn), older)
    with db_connect(db_url) as conn:
        assert conn.execute(text("SELECT version_num FROM alembic_version")).scalar() == older
    store = open_store(db_url)  # migrates to the head, filling the caches in
    try:
        checked, bad = _mismatches(store)
        assert checked > 8 and bad == []
        with store.session() as s:
            assert s.scalar(select(m.Trial.score).where(m.Trial.operator == "bob")) == 1
            assert s.scalar(select(func.count()).where(m.Trial.tags.is_not(None))) == 5
            assert sorted(
                s.scalars(select(m.Trial.stages).where(m.Trial.stages.is_not(None)))
            ) == sorted(STAGES_CACHED)
    finally:
        store.close()
