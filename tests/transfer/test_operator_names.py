"""One-line names (issue 26, item 10): an operator name with a newline or an escape sequence is
refused where it enters (`run`, `serve`, `amend`, `unblind`, the login name), with one line and
nothing written; and whatever text the store does hold in a free-text column (an operator
name written before names were checked, a binding, an artifact path) survives export ->
import -> export, where a newline in an operator name used to make the export refuse to
re-import, blaming an unterminated quote.

Every command runs in this process (typer's CliRunner on the real app).
"""

from __future__ import annotations

import csv
from datetime import datetime

import pytest
from sqlalchemy import text
from typer.testing import CliRunner

from evo0_eval.cli.main import app
from evo0_eval.errors import UserError
from evo0_eval.protocol.loader import load_protocol
from evo0_eval.scoring import Outcome
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import lifecycle, lookups, outcome_versions
from tests.conftest import SMALL, db_connect, write

PROTOCOL = SMALL.replace("seed: 7", "seed: 7\nblinding: false")
BAD_NAMES = ["ann\nbob", "ann\rbob", "ann\x1b]0;x\x07", "tab\there", "x" * 65, " ", "\x9b2J"]


def invoke(*args: str, input: str = "quit\n"):
    return CliRunner().invoke(app, list(args), input=input)


def refused(res, option: str = "--operator") -> str:
    exc = res.exception
    assert isinstance(exc, UserError), (type(exc), exc, res.output[-1500:])
    assert exc.location == option and "\n" not in str(exc), str(exc)
    return str(exc)


@pytest.fixture
def proto(tmp_path):
    return write(tmp_path / "small.yaml", PROTOCOL)


def _campaign(db: str, proto, operator: str = "ann", **extra) -> None:
    store = open_store(db)
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(proto))
        for i, t in enumerate(lookups.pending_trials(s, camp.id)):
            o = (
                Outcome(score=i % 6)
                if t.task == "ring"
                else Outcome(success=False, stages=(True, False))
                if t.condition == "distractor"
                else Outcome(success=bool(i % 2))
            )
            outcome_versions.record_outcome(
                s,
                t,
                o,
                operator,
                datetime(2025, 7, 1, 9, i),
                datetime(2025, 7, 1, 9, i, 30),
                **extra,
            )
    store.close()


@pytest.mark.parametrize("name", BAD_NAMES, ids=range(len(BAD_NAMES)))
def test_run_and_serve_refuse_a_name_that_is_not_one_printable_line(
    tmp_path, proto, name, monkeypatch
):
    import evo0_eval.web.serve as web_serve

    monkeypatch.setattr(web_serve, "serve", lambda *a, **k: None)
    db = tmp_path / "t.db"
    for command in ("run", "serve"):
        line = refused(invoke(command, str(proto), "--db", str(db), "--operator", name))
        assert "printable characters on one line" in line, line
        assert "\x1b" not in line and "\x9b" not in line
    assert not db.exists()  # nothing written: not even the database


def test_amend_and_unblind_refuse_such_a_name_and_write_nothing(tmp_path, proto):
    db = str(tmp_path / "t.db")
    _campaign(db, proto)
    refused(
        invoke("amend", "1", "--db", db, "--notes", "x", "--reason", "r", "--operator", "ann\nbob")
    )
    refused(invoke("unblind", "1", "--db", db, "--reason", "r", "--operator", "a\x1b[2J"))
    with db_connect(db) as conn:
        assert conn.execute(text("SELECT count(*) FROM outcomes WHERE version > 1")).scalar() == 0
        assert (
            conn.execute(
                text("SELECT count(*) FROM events WHERE kind IN ('amend', 'unblind')")
            ).scalar()
            == 0
        )


def test_the_login_name_is_held_to_the_same_rule(tmp_path, proto, monkeypatch):
    import getpass

    monkeypatch.setattr(getpass, "getuser", lambda: "eve\nmallory")
    line = refused(invoke("run", str(proto), "--db", str(tmp_path / "t.db")))
    assert line.startswith("--operator: the login name"), line
    monkeypatch.setattr(getpass, "getuser", lambda: "eve")
    res = invoke("run", str(proto), "--db", str(tmp_path / "t.db"))
    assert res.exit_code == 0, (res.exception, res.output[-1500:])


@pytest.mark.parametrize("fmt", ["csv", "jsonl"])
def test_stored_free_text_with_line_breaks_round_trips(tmp_path, proto, fmt):
    """Text the store holds (here written through its API, as an older evo0-eval or a script
    would have) is exported and imported back exactly."""
    db = str(tmp_path / "t.db")
    operator, binding, artifact = "ann\nbob", "scripted:x\r\ny", "videos/a\nb.mp4"
    _campaign(db, proto, operator=operator, binding=binding, artifact=artifact)
    first = tmp_path / f"first.{fmt}"
    assert invoke("export", "--db", db, "--format", fmt, "--out", str(first)).exit_code == 0
    again = str(tmp_path / "again.db")
    res = invoke("import", str(first), "--protocol", str(proto), "--db", again)
    assert res.exit_code == 0, (res.exception, res.output[-1500:])
    with db_connect(again) as conn:
        assert set(conn.execute(text("SELECT operator FROM outcomes")).scalars()) == {operator}
        assert set(conn.execute(text("SELECT binding FROM trials")).scalars()) == {binding}
        assert set(conn.execute(text("SELECT artifact FROM trials")).scalars()) == {artifact}
    second = tmp_path / f"second.{fmt}"
    assert invoke("export", "--db", again, "--format", fmt, "--out", str(second)).exit_code == 0
    if fmt == "csv":
        keep = [
            "task",
            "condition",
            "level",
            "initial",
            "policy",
            "success",
            "score",
            "stages",
            "operator",
            "binding",
            "artifact",
            "started_at",
            "ended_at",
        ]
        rows = []
        for f in (first, second):
            with open(f, newline="") as fh:
                rows.append([{k: r[k] for k in keep} for r in csv.DictReader(fh)])
        assert rows[0] == rows[1]


def test_a_line_break_in_an_id_column_is_still_an_unterminated_quote(tmp_path, proto):
    bad = tmp_path / "bad.csv"
    bad.write_text('task,policy,initial,success\nring,"pi0\nring",1,y\n')
    res = invoke("import", str(bad), "--protocol", str(proto), "--db", str(tmp_path / "t.db"))
    assert isinstance(res.exception, UserError), res.exception
    assert "unterminated quote" in str(res.exception), str(res.exception)
