"""outcome_versions.record_outcome refuses a first score for a trial that is no longer pending, checked
inside the write transaction (a stale object in another session cannot score it twice)."""

from __future__ import annotations

import pytest
from sqlalchemy import func, select

from evo0_eval.campaign import open_campaign
from evo0_eval.errors import UserError
from evo0_eval.protocol import load_protocol
from evo0_eval.scoring import Outcome
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import invalidation, lookups, outcome_versions, rollouts
from tests.conftest import SMALL, write


def test_a_stale_session_cannot_score_a_trial_twice(tmp_path):
    store = open_store(str(tmp_path / "t.db"))
    camp = open_campaign(store, load_protocol(write(tmp_path / "s.yaml", SMALL)))
    with store.session() as a, store.session() as b:
        stale = lookups.next_pending(a, camp.id)
        fresh = b.get(m.Trial, stale.id)
        spec_ok = Outcome(score=3) if stale.task == "ring" else Outcome(success=True)
        if stale.condition == "distractor":
            spec_ok = Outcome(success=True, stages=(True, True))
        outcome_versions.record_outcome(b, fresh, spec_ok, "b")
        assert stale.status == m.PENDING  # a's copy has not seen b's write
        with pytest.raises(UserError, match="not pending"):
            outcome_versions.record_outcome(a, stale, spec_ok, "a")
        n = a.scalar(
            select(func.count()).select_from(m.Outcome).where(m.Outcome.trial_id == stale.id)
        )
        assert n == 1
        # an amendment of a scored trial is still a new version
        outcome_versions.amend(a, a.get(m.Trial, stale.id), spec_ok, "typo", "a")
        assert a.get(m.Trial, stale.id).outcome.version == 2


def test_running_trial_agrees_with_repo_current_trial(tmp_path):
    from evo0_eval.store.reads import trial_state as cq

    store = open_store(str(tmp_path / "t.db"))
    camp = open_campaign(store, load_protocol(write(tmp_path / "s.yaml", SMALL)))
    with store.session() as s:

        def same():
            a, b = cq.running_trial(s, camp.id), rollouts.current_trial(s, camp.id)
            assert (a and a.id) == (b and b.id)
            return a

        assert same() is None
        first, second = lookups.pending_trials(s, camp.id)[:2]
        rollouts.start_trial(s, first, "op")
        assert same().id == first.id
        rollouts.start_trial(s, second, "op")
        assert same().id == second.id
        invalidation.invalidate(s, second, "fault", "op")
        assert same() is None
        rollouts.start_trial(s, first, "op")
        assert same().id == first.id
        assert cq.running_since(s, camp.id, first.id) is not None
        outcome_versions.undo_last(
            s, camp.id, "op"
        )  # nothing scored yet: an undo of nothing is no event
        assert same().id == first.id
