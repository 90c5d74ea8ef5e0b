"""A NUL in typed or posted text (issue 26, item 9): PostgreSQL's text columns cannot hold
one and SQLite would, so every face refuses it where it enters, on both stores: the terminal
in one line and asks again (nothing typed is lost, the session goes on), the API with 422,
and the store itself before writing, for any other caller."""

from __future__ import annotations

import io

import pytest
from sqlalchemy import func, select

from evo0_eval.backends.operator import OperatorSession
from evo0_eval.backends.terminal import Terminal
from evo0_eval.campaign import open_campaign
from evo0_eval.errors import UserError
from evo0_eval.protocol import load_protocol
from evo0_eval.scoring import Outcome
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import invalidation, lookups, outcome_versions
from tests.conftest import write

TINY = """\
name: tiny
version: 1
seed: 3
policies: {baseline: pi0, compare: [evo0]}
failure_tags: [no_grasp]
tasks:
  - {id: pick, title: Pick, instruction: pick it, trials: 1, setup: "Can on {initial}."}
"""


@pytest.fixture
def camp(db_url, tmp_path):
    store = open_store(db_url)
    loaded = load_protocol(write(tmp_path / "tiny.yaml", TINY))
    yield store, open_campaign(store, loaded, operator="ann")
    store.close()


def _notes(store) -> list[str]:
    with store.session() as s:
        return list(s.scalars(select(m.Outcome.notes).order_by(m.Outcome.id)))


def test_a_nul_in_a_notes_line_is_refused_and_asked_again(camp):
    store, c = camp
    typed = "\ny\nslid\x00 off\nslid off\n" + "\ny\n\n"  # Ctrl-@ in the first trial's notes
    stdin, out, err = io.StringIO(typed), io.StringIO(), io.StringIO()
    sess = OperatorSession.open(
        store,
        c.id,
        Terminal(stdin, out, err, interactive=False),
        "ann",
        protocol=c.protocol,
        sleep=lambda _: None,
    )
    assert sess.run() == "finished"
    lines = [ln for ln in err.getvalue().splitlines() if "NUL" in ln]
    assert len(lines) == 1 and "type it again" in lines[0]
    assert _notes(store) == ["slid off", ""]


def test_a_nul_in_an_invalid_reason_is_refused_and_asked_again(camp):
    store, c = camp
    typed = "invalid gripper\x00 fault\ninvalid gripper fault\n" + "\ny\n\n" * 3
    stdin, out, err = io.StringIO(typed), io.StringIO(), io.StringIO()
    sess = OperatorSession.open(
        store,
        c.id,
        Terminal(stdin, out, err, interactive=False),
        "ann",
        protocol=c.protocol,
        sleep=lambda _: None,
    )
    assert sess.run() == "finished"
    assert err.getvalue().count("NUL character") == 1
    with store.session() as s:
        assert s.scalars(
            select(m.Trial.invalid_reason).where(m.Trial.status == m.INVALID)
        ).all() == ["gripper fault"]


def test_the_store_refuses_a_nul_on_every_database(camp):
    store, c = camp
    with store.session() as s:
        trial = lookups.next_pending(s, c.id)
        with pytest.raises(
            UserError, match=f"trial {trial.id}: the notes contains a NUL.*nothing was written"
        ):
            outcome_versions.record_outcome(s, trial, Outcome(success=True, notes="a\x00b"), "ann")
        with pytest.raises(UserError, match="the reason contains a NUL"):
            invalidation.invalidate(s, trial, "fault\x00", "ann")
        with pytest.raises(UserError, match="the operator contains a NUL"):
            outcome_versions.record_outcome(s, trial, Outcome(success=True), "a\x00nn")
        assert s.scalar(select(func.count()).select_from(m.Outcome)) == 0
        assert lookups.get_trial(s, trial.id).status == m.PENDING
