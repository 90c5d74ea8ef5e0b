import pytest
from sqlalchemy import func, select, text

from evo0_eval.errors import UserError
from evo0_eval.protocol import load_protocol
from evo0_eval.scoring import Outcome
from evo0_eval.store.leases import holders, locks
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import (
    invalidation,
    journal,
    lifecycle,
    lookups,
    outcome_versions,
    rollouts,
)


@pytest.fixture
def store(db_url):
    st = open_store(db_url)
    yield st
    st.close()


def test_sqlite_is_durable(tmp_path):
    """SQLite-only: WAL and synchronous=FULL are SQLite pragmas (PostgreSQL is durable by
    its own configuration)."""
    store = open_store(str(tmp_path / "t.db"))
    with store.engine.connect() as c:
        assert c.execute(text("PRAGMA journal_mode")).scalar() == "wal"
        assert c.execute(text("PRAGMA synchronous")).scalar() == 2  # FULL
        assert c.execute(text("PRAGMA foreign_keys")).scalar() == 1


def test_campaign_pins_protocol_and_writes_plan(store, small_protocol):
    loaded = load_protocol(small_protocol)
    with store.session() as s:
        camp = lifecycle.create_campaign(s, loaded)
        assert camp.protocol_sha256 == loaded.sha256 and camp.seed == 7
        assert "Ring task" in camp.protocol_json and camp.protocol_source.startswith("name: small")
        assert lookups.count_status(s, camp.id, m.PENDING) == 12
        assert lookups.campaign_protocol(camp) == loaded.protocol


def test_outcomes_are_versioned_never_overwritten(store, small_protocol):
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(small_protocol))
        trial = lookups.next_pending(s, camp.id)
        outcome_versions.record_outcome(s, trial, Outcome(score=3), "ann")
        outcome_versions.amend(s, trial, Outcome(score=4), "misread ring", "bob")
        versions = s.execute(
            select(m.Outcome.version, m.Outcome.score, m.Outcome.reason).where(
                m.Outcome.trial_id == trial.id
            )
        ).all()
        assert versions == [(1, 3, None), (2, 4, "misread ring")]
        assert trial.outcome.score == 4
        kinds = list(s.scalars(select(m.Event.kind).order_by(m.Event.id)))
        assert kinds == ["created", "score", "amend"]


def test_undo_and_invalidate_keep_the_audit(store, small_protocol):
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(small_protocol))
        first = lookups.next_pending(s, camp.id)
        outcome_versions.record_outcome(s, first, Outcome(score=2), "ann")
        assert outcome_versions.undo_last(s, camp.id, "ann").id == first.id
        assert lookups.next_pending(s, camp.id).id == first.id
        repl = invalidation.invalidate(s, first, "gripper fault", "ann")
        assert (repl.task, repl.initial, repl.policy, repl.replaces_id) == (
            first.task,
            first.initial,
            first.policy,
            first.id,
        )
        # At the end of its own cell (2 initials x 2 policies), later trials moved down one.
        assert repl.seq == 4 and repl.code != first.code
        seqs = list(
            s.scalars(
                select(m.Trial.seq).where(m.Trial.campaign_id == camp.id).order_by(m.Trial.seq)
            )
        )
        assert seqs == list(range(13))
        cells = [(t.task, t.condition, t.level) for t in lookups.pending_trials(s, camp.id)]
        assert len([c for i, c in enumerate(cells) if i == 0 or cells[i - 1] != c]) == len(
            set(cells)
        )
        assert s.scalar(select(func.count()).select_from(m.Outcome)) == 1
        assert first.status == m.INVALID and first.invalid_reason == "gripper fault"


def test_stage_outcomes_are_tidy_rows(store, small_protocol):
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(small_protocol))
        t = next(t for t in lookups.pending_trials(s, camp.id) if t.condition == "distractor")
        row = outcome_versions.record_outcome(
            s, t, Outcome(success=False, stages=(True, False)), "ann"
        )
        assert [(st.stage, st.passed) for st in row.stages] == [
            ("picked_correct", True),
            ("placed", False),
        ]


def test_changed_protocol_under_recorded_trials_is_refused(store, small_protocol, tmp_path):
    with store.session() as s:
        lifecycle.create_campaign(s, load_protocol(small_protocol))
        small_protocol.write_text(small_protocol.read_text().replace("center it", "centre it"))
        with pytest.raises(UserError, match="bump 'version'.*--new"):
            lifecycle.campaign_for_run(s, load_protocol(small_protocol), seed=None, new=False)
        assert lifecycle.campaign_for_run(
            s, load_protocol(small_protocol), seed=None, new=True
        ) == (
            None,
            True,
        )


def test_missing_folder_and_newer_schema(tmp_path):
    with pytest.raises(UserError, match="does not exist"):
        open_store(str(tmp_path / "nowhere" / "t.db"))
    st = open_store(str(tmp_path / "t.db"))
    with st.engine.begin() as c:
        c.execute(text("UPDATE alembic_version SET version_num='9999'"))
    st.close()
    with pytest.raises(UserError, match="newer than this evo0-eval"):
        open_store(str(tmp_path / "t.db"))


def test_schema_head_matches_alembic_scripts():
    from alembic.config import Config
    from alembic.script import ScriptDirectory

    from evo0_eval.store.schema.state import MIGRATIONS_DIR, SCHEMA_HEAD

    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS_DIR))
    assert ScriptDirectory.from_config(cfg).get_current_head() == SCHEMA_HEAD


def test_migrated_schema_matches_models(store):
    from alembic.autogenerate import compare_metadata
    from alembic.migration import MigrationContext

    with store.engine.connect() as c:
        assert compare_metadata(MigrationContext.configure(c), m.Base.metadata) == []


def _foreign_lock(s, camp_id, *, pid=1, host=None, expires_in=60):
    from datetime import timedelta

    now = journal.utcnow()
    s.add(
        m.Lock(
            campaign_id=camp_id,
            holder="ann",
            host=host or __import__("socket").gethostname(),
            pid=pid,
            heartbeat=now,
            token="t" * 32,
            pid_ns=holders.pid_namespace(),
            expires_at=now + timedelta(seconds=expires_in),
        )
    )
    s.commit()


def test_lock_names_holder_and_stale_lock_is_taken_over(store, small_protocol):
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(small_protocol))
        _foreign_lock(s, camp.id)  # pid 1 is alive: held
        with pytest.raises(UserError, match="being run by ann"):
            locks.acquire(s, camp.id, "bob")
        s.execute(text("UPDATE locks SET pid = :p"), {"p": 2**22 + 12345})  # a killed process
        s.commit()
        lease = locks.acquire(s, camp.id, "bob")
        assert locks.holder(s, camp.id).holder == "bob"
        assert locks.holder(s, camp.id).token == lease.token != "t" * 32


def test_live_holder_elsewhere_is_not_taken_over_until_its_lease_expires(store, small_protocol):
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(small_protocol))
        _foreign_lock(s, camp.id, pid=2**22 + 12345, host="other-host")  # pid means nothing here
        with pytest.raises(UserError, match="being run by ann .*other-host"):
            locks.acquire(s, camp.id, "bob")
        s.execute(text("DELETE FROM locks"))
        s.commit()
        _foreign_lock(s, camp.id, host="other-host", expires_in=-1)  # nobody renewed it
        assert locks.acquire(s, camp.id, "bob").holder == "bob"


def test_a_holder_that_lost_its_lease_writes_nothing(store, small_protocol):
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(small_protocol))
        first = locks.acquire(s, camp.id, "ann")
        s.execute(text("UPDATE locks SET expires_at = '2000-01-01 00:00:00'"))  # ann stalled
        s.commit()
        second = locks.acquire(s, camp.id, "bob")
        trial = lookups.next_pending(s, camp.id)
        with pytest.raises(
            UserError,
            match=f"lost the lock on campaign {camp.id} to bob.*"
            f"nothing was written for trial {trial.id}",
        ):
            outcome_versions.record_outcome(s, trial, Outcome(score=3), "ann", lease=first)
        with pytest.raises(locks.LockLost):
            invalidation.invalidate(s, trial, "fault", "ann", lease=first)
        with pytest.raises(locks.LockLost):
            first.refresh()
        assert s.scalar(select(func.count()).select_from(m.Outcome)) == 0
        assert lookups.next_pending(s, camp.id).status == m.PENDING
        outcome_versions.record_outcome(
            s, lookups.next_pending(s, camp.id), Outcome(score=3), "bob", lease=second
        )
        first.release()  # releasing a lost lease leaves the new holder's lock alone
        assert locks.holder(s, camp.id).holder == "bob"
        second.release()
        assert locks.holder(s, camp.id) is None


def test_writes_and_heartbeat_extend_the_lease(store, small_protocol):
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(small_protocol))
        lease = locks.acquire(s, camp.id, "ann")
        s.execute(text("UPDATE locks SET expires_at = '2000-01-01 00:00:00'"))
        s.commit()
        outcome_versions.record_outcome(
            s, lookups.next_pending(s, camp.id), Outcome(score=3), "ann", lease=lease
        )
        assert locks.holder(s, camp.id).expires_at > journal.utcnow()
        s.execute(text("UPDATE locks SET expires_at = '2000-01-01 00:00:00'"))
        s.commit()
        lease.refresh()
        assert locks.holder(s, camp.id).expires_at > journal.utcnow()
        with lease:  # the heartbeat thread starts and stops explicitly; exit releases
            assert lease._thread is not None and lease._thread.is_alive()
        assert lease._thread is None and locks.holder(s, camp.id) is None


def test_finished_campaign_is_not_silently_repeated(store, small_protocol):
    loaded = load_protocol(small_protocol)
    with store.session() as s:
        camp, created = lifecycle.open_or_create_campaign(
            s, loaded, seed=None, new=False, backend="operator", operator="ann"
        )
        assert created
        for t in lookups.pending_trials(s, camp.id):
            outcome_versions.record_outcome(
                s,
                t,
                Outcome(
                    success=True,
                    score=1,
                    stages=(True, True) if t.condition == "distractor" else None,
                ),
                "ann",
            )
        assert lifecycle.open_or_create_campaign(
            s, loaded, seed=None, new=False, backend="operator", operator="ann"
        ) == (camp, False)  # not yet marked
        lifecycle.mark_finished(s, camp, "ann")
        with pytest.raises(UserError, match=f"campaign {camp.id} .* is finished.*--new"):
            lifecycle.open_or_create_campaign(
                s, loaded, seed=None, new=False, backend="operator", operator="ann"
            )
        again, created = lifecycle.open_or_create_campaign(
            s, loaded, seed=None, new=True, backend="operator", operator="ann"
        )
        assert created and again.id != camp.id


def test_tampered_protocol_json_is_one_line(store, small_protocol):
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(small_protocol))
        for bad in ("{not json", '{"name": 3}', "[]"):
            camp.protocol_json = bad
            with pytest.raises(UserError, match="pinned in the database does not parse") as e:
                lookups.campaign_protocol(camp)
            assert "\n" not in str(e.value)


def test_old_database_is_migrated_on_open(tmp_path, small_protocol):
    """A trials.db written at revision 0001 opens at head with its trials intact."""
    from alembic import command
    from alembic.config import Config
    from sqlalchemy import create_engine, inspect

    from evo0_eval.store.schema.db import current_revision
    from evo0_eval.store.schema.state import MIGRATIONS_DIR, SCHEMA_HEAD

    engine = create_engine(f"sqlite:///{tmp_path / 'old.db'}")
    cfg = Config()
    cfg.set_main_option("script_location", str(MIGRATIONS_DIR))
    with engine.begin() as conn:
        cfg.attributes["connection"] = conn
        command.upgrade(cfg, "0001")
    assert current_revision(engine) == "0001"
    store = open_store(str(tmp_path / "old.db"))
    assert current_revision(store.engine) == SCHEMA_HEAD
    with store.engine.connect() as c:
        assert "ix_trials_cell" in {i["name"] for i in inspect(c).get_indexes("trials")}


def test_reading_commands_do_not_create_a_database(tmp_path):
    with pytest.raises(UserError, match="no evo0-eval database"):
        open_store(str(tmp_path / "absent.db"), create=False)
    assert not (tmp_path / "absent.db").exists()


def test_db_location_from_flag_env_or_default(tmp_path, monkeypatch):
    from evo0_eval.store.schema.db import resolve_url

    monkeypatch.chdir(tmp_path)
    monkeypatch.delenv("EVO0_EVAL_DB", raising=False)
    assert resolve_url(None) == ("sqlite:///trials.db", "trials.db")
    monkeypatch.setenv("EVO0_EVAL_DB", str(tmp_path / "env.db"))
    assert resolve_url(None)[1] == str(tmp_path / "env.db")
    assert resolve_url("sqlite:////x/y.db") == ("sqlite:////x/y.db", "sqlite:////x/y.db")
    assert resolve_url(str(tmp_path / "flag.db"))[1] == str(tmp_path / "flag.db")


def test_the_heartbeat_thread_renews_the_lease(store, small_protocol):
    import time

    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(small_protocol))
        lease = locks.acquire(s, camp.id, "ann")
        lease.heartbeat_s = 0.01
        s.execute(text("UPDATE locks SET expires_at = '2000-01-01 00:00:00'"))
        s.commit()
        with lease:
            deadline = time.monotonic() + 30  # a bound on waiting, not a timing assertion
            while (
                locks.holder(s, camp.id).expires_at < journal.utcnow()
                and time.monotonic() < deadline
            ):
                time.sleep(0.01)
            assert locks.holder(s, camp.id).expires_at > journal.utcnow()
            s.execute(text("UPDATE locks SET token = 'stolen'"))
            s.commit()
            while lease.lost is None and time.monotonic() < deadline:
                time.sleep(0.01)
            assert lease.lost and "lost the lock" in lease.lost


def test_current_trial_follows_start_events(store, small_protocol):
    """The router and the console read the running trial from `start` events."""
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(small_protocol))
        first, second = lookups.pending_trials(s, camp.id)[:2]
        assert rollouts.current_trial(s, camp.id) is None
        rollouts.start_trial(s, first, "ann")
        assert rollouts.current_trial(s, camp.id).id == first.id
        outcome_versions.record_outcome(s, first, Outcome(score=2), "ann")
        assert rollouts.current_trial(s, camp.id) is None  # scored: nothing runs now
        with pytest.raises(UserError, match="only a pending trial"):
            rollouts.start_trial(s, first, "ann")
        rollouts.start_trial(s, second, "ann")
        assert rollouts.current_trial(s, camp.id).id == second.id
        invalidation.invalidate(s, second, "gripper fault", "ann")
        assert rollouts.current_trial(s, camp.id) is None


def test_concurrent_amends_number_their_versions_in_turn(store, small_protocol):
    """While one amend's transaction holds the trial, a second waits and then writes the
    next version (PostgreSQL's READ COMMITTED would otherwise let both read max = 1)."""
    import threading

    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(small_protocol))
        trial = lookups.next_pending(s, camp.id)
        outcome_versions.record_outcome(s, trial, Outcome(score=3), "ann")
        tid = trial.id
    done = threading.Event()

    def second_amend():
        with store.session() as s2:
            outcome_versions.amend(
                s2, lookups.get_trial(s2, tid), Outcome(score=5), "second", "bob"
            )
        done.set()

    with store.session() as first:
        outcome_versions._hold_scored(
            first, first.get(m.Trial, tid)
        )  # the first amend, mid-transaction
        worker = threading.Thread(target=second_amend)
        worker.start()
        assert not done.wait(0.5)  # blocked behind the first
        first.add(
            m.Outcome(
                trial_id=tid,
                version=2,
                success=None,
                score=4,
                tags=[],
                notes="",
                operator="ann",
                recorded_at=journal.utcnow(),
                extra={},
            )
        )
        first.commit()
    worker.join(timeout=30)
    assert done.is_set()
    with store.session() as s:
        versions = s.execute(
            select(m.Outcome.version, m.Outcome.score)
            .where(m.Outcome.trial_id == tid)
            .order_by(m.Outcome.id)
        ).all()
    assert [tuple(v) for v in versions] == [(1, 3), (2, 4), (3, 5)]


def test_an_amend_of_a_trial_undone_meanwhile_writes_nothing(store, small_protocol):
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(small_protocol))
        trial = lookups.next_pending(s, camp.id)
        outcome_versions.record_outcome(s, trial, Outcome(score=3), "ann")
        tid, cid = trial.id, camp.id
    with store.session() as stale, store.session() as other:
        seen = lookups.get_trial(stale, tid)
        assert seen.status == m.DONE  # what an amend from another face last read
        outcome_versions.undo_last(other, cid, "ann")
        with pytest.raises(UserError, match="not scored: it was undone"):
            outcome_versions.amend(stale, seen, Outcome(score=4), "late", "bob")
    with store.session() as s:
        assert (
            s.scalar(select(func.count()).select_from(m.Outcome).where(m.Outcome.trial_id == tid))
            == 1
        )
