"""The operator session driven through injected streams: hostile input (bad UTF-8, huge
lines, control characters), Ctrl-C, a busy database, a broken executor, a lost lease."""

from __future__ import annotations

import io
import os

import pytest
from sqlalchemy import func, select
from sqlalchemy.exc import OperationalError

from evo0_eval.backends import operator as op
from evo0_eval.backends.operator import OperatorBackend, OperatorSession
from evo0_eval.backends.terminal import Terminal
from evo0_eval.campaign import open_campaign, run_campaign
from evo0_eval.errors import UserError
from evo0_eval.protocol import load_protocol
from evo0_eval.protocol.arms import Executor
from evo0_eval.store.leases import locks
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import lookups, outcome_versions
from tests.conftest import write

TINY = """\
name: tiny
version: 1
seed: 3
policies: {baseline: pi0, compare: [evo0]}
failure_tags: [no_grasp]
tasks:
  - id: pick
    title: "Pick \\e]8;;http://evil\\a[link=http://evil]x[/link] [red on red]hid[/]"
    instruction: "pick \\e[2J it"
    trials: 1
    setup: "Can on {initial}."
"""
SCORE_ONE = "\ny\n\n"  # rollout, success (no tags asked after one), notes


@pytest.fixture
def camp(tmp_path):
    store = open_store(str(tmp_path / "t.db"))
    loaded = load_protocol(write(tmp_path / "tiny.yaml", TINY))
    return store, open_campaign(store, loaded, operator="ann")


def _streams(data: bytes | str):
    raw = io.BytesIO(data if isinstance(data, bytes) else data.encode())
    return io.TextIOWrapper(raw, encoding="utf-8"), io.StringIO(), io.StringIO()


def _session(store, camp, stdin, out, err, **kw):
    s = store.session().__enter__()
    term = Terminal(stdin, out, err, interactive=kw.pop("interactive", False))
    return s, OperatorSession.open(
        store,
        camp.id,
        term,
        "ann",
        protocol=camp.protocol,
        sleep=lambda _: None,
        **kw,
    )


def _outcomes(store) -> int:
    with store.session() as s:
        return s.scalar(select(func.count()).select_from(m.Outcome))


def test_invalid_utf8_is_asked_again_and_nothing_is_lost(camp):
    store, c = camp
    stdin, out, err = _streams(b"\xff\xfe\n" + b"\n\xc3(\ny\n\n" + SCORE_ONE.encode())
    _, sess = _session(store, c, stdin, out, err)
    assert sess.run() == "finished"
    assert err.getvalue().count("not valid UTF-8") == 2
    assert _outcomes(store) == 2


def test_a_huge_answer_is_refused_without_being_echoed(camp):
    store, c = camp
    huge = "x" * 30_000_000
    stdin, out, err = _streams(f"{huge}\n\n{huge[:5000]}\ny\n\n{SCORE_ONE}")
    _, sess = _session(store, c, stdin, out, err)
    assert sess.run() == "finished"
    lines = err.getvalue().splitlines()
    assert "answer too long (30000001 characters" in lines[0]
    assert len(lines) == 2 and all(len(line) < 300 for line in lines)  # the 5000-x answer
    assert len(out.getvalue()) < 5000


@pytest.mark.parametrize("interactive", [False, True])
def test_protocol_text_cannot_drive_the_terminal(camp, interactive):
    store, c = camp
    stdin, out, err = _streams(SCORE_ONE * 2)
    _, sess = _session(store, c, stdin, out, err, interactive=interactive)
    sess.run()
    shown = out.getvalue()
    assert "\x1b" not in shown and "\x07" not in shown
    assert "\\x1b]8;;http://evil\\x07" in shown and "\\x1b[2J" in shown
    assert "[link=http://evil]x[/link] [red on red]hid[/]" in shown  # literal, not markup


def test_ctrl_c_stores_nothing_partial_and_says_how_to_resume(camp):
    store, c = camp

    class Interrupting(io.StringIO):
        def readline(self, *a):
            line = super().readline(*a)
            if line.strip() != "y":
                return line
            raise KeyboardInterrupt

    out = io.StringIO()
    term = Terminal(Interrupting(SCORE_ONE * 2), out, io.StringIO(), interactive=False)
    result = run_campaign(store, c, OperatorBackend("ann", term=term))
    assert result.interrupted and result.remaining == 2
    assert out.getvalue().rstrip().endswith(op.INTERRUPTED)
    assert _outcomes(store) == 0
    with store.session() as s:
        assert locks.holder(s, c.id) is None


def test_a_busy_database_is_retried_with_the_answers_kept(camp, monkeypatch):
    store, c = camp
    real, calls = outcome_versions.record_outcome, []

    def flaky(*a, **kw):
        calls.append(1)
        if len(calls) <= 2:
            raise OperationalError("INSERT", {}, Exception("database is locked"))
        return real(*a, **kw)

    monkeypatch.setattr(outcome_versions, "record_outcome", flaky)
    stdin, out, err = _streams("\nn\nno_grasp\nmy note\n")
    _, sess = _session(store, c, stdin, out, err)
    with pytest.raises(EOFError):
        sess.run()
    assert err.getvalue().count("warning: the database is locked") == 2
    with store.session() as s:
        assert s.execute(select(m.Outcome.success, m.Outcome.tags, m.Outcome.notes)).all() == [
            (False, ["no_grasp"], "my note")
        ]


def test_a_database_locked_for_good_names_the_answers(camp, monkeypatch):
    store, c = camp

    def locked(*a, **kw):
        raise OperationalError("INSERT", {}, Exception("database is locked"))

    monkeypatch.setattr(outcome_versions, "record_outcome", locked)
    stdin, out, err = _streams("\nn\nno_grasp\nslipped off\n")
    _, sess = _session(store, c, stdin, out, err)
    with pytest.raises(
        UserError,
        match="could not save trial .*failure, no_grasp, notes 'slipped off'.*stayed locked",
    ):
        sess.run()


def test_an_executor_that_cannot_run_is_one_line_and_the_trial_can_be_invalid(camp, tmp_path):
    store, c = camp
    script = tmp_path / "robot.sh"
    script.write_text("#!/bin/sh\n")
    os.chmod(script, 0o644)
    for command in ([str(tmp_path)], [str(script)], [str(tmp_path / "nope")]):
        stdin, out, err = _streams("\ninvalid robot launcher broken\nquit\n")
        s, sess = _session(store, c, stdin, out, err, executor=Executor(command=command))
        assert sess.run() == "quit"
        s.close()
        assert (
            err.getvalue().startswith("error: executor ") and len(err.getvalue().splitlines()) == 1
        )
    with store.session() as s:
        assert lookups.count_status(s, c.id, m.INVALID) == 3


def test_progress_comes_from_the_store_summary(camp):
    store, c = camp
    stdin, out, err = _streams(SCORE_ONE + "invalid fault\n")
    _, sess = _session(store, c, stdin, out, err)
    with pytest.raises(EOFError):
        sess.run()
    shown = out.getvalue()
    assert "Progress: 0/2 scored, 0 invalid" in shown and "Progress: 1/2 scored, 0 invalid" in shown
    assert "Progress: 1/2 scored, 1 invalid" in shown and "This cell: 1/2 scored" in shown


def test_a_lost_lease_writes_nothing(camp):
    store, c = camp
    with store.session() as s:
        lease = locks.acquire(s, c.id, "ann")
        s.execute(m.Lock.__table__.update().values(token="someone-else"))
        s.commit()
    stdin, out, err = _streams(SCORE_ONE)
    _, sess = _session(store, c, stdin, out, err, lease=lease)
    with pytest.raises(UserError, match="lost the lock on campaign .* nothing was written"):
        sess.run()
    assert _outcomes(store) == 0
