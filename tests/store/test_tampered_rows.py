"""Rows changed outside evo0-eval (issue 26, item 10): `export`, `report`, `run` and `status` on
a database tampered with raw SQL give one line naming the table's row and the column, exit 1
(the CLI's code for a user error), never a traceback.

The database is real: a campaign scored half-way through the store's own API, then one
value overwritten with SQL of the test's own. Every command runs in this process.
"""

from __future__ import annotations

import re
from datetime import datetime, timedelta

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

T0 = datetime(2025, 7, 1, 9, 0, 0)
PROTOCOL = SMALL.replace("seed: 7", "seed: 7\nblinding: false")


@pytest.fixture
def scored(tmp_path):
    """(protocol path, db path, id of a scored staged trial, id of a scored tagged trial)."""
    return _scored(tmp_path, str(tmp_path / "t.db"))


def _scored(tmp_path, db: str):
    proto = write(tmp_path / "small.yaml", PROTOCOL)
    store = open_store(db)
    staged = tagged = None
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(proto))
        trials = lookups.pending_trials(s, camp.id)
        for i, t in enumerate(trials[:-2]):  # two left pending: the campaign runs on
            if t.condition == "distractor":
                o, staged = Outcome(success=False, stages=(True, False), tags=("dropped",)), t.id
            elif t.task == "ring":
                o = Outcome(score=i % 6, tags=("no_grasp",) if i % 6 < 5 else ())
            else:
                o, tagged = Outcome(success=False, tags=("no_grasp",)), t.id
            outcome_versions.record_outcome(
                s, t, o, "ann", T0 + timedelta(minutes=i), T0 + timedelta(minutes=i, seconds=30)
            )
    store.close()
    assert staged and tagged
    return proto, db, staged, tagged


def tamper(db: str, sql: str, **params) -> None:
    with db_connect(db) as conn:
        assert conn.execute(text(sql), params).rowcount == 1
        conn.commit()


def invoke(*args: str, input: str = "quit\n"):
    res = CliRunner().invoke(app, list(args), input=input)
    return res


def assert_one_line(res, pattern: str) -> None:
    """The command ended with a UserError (main() prints it as one line, exit 1)."""
    exc = res.exception
    assert isinstance(exc, UserError), (type(exc), exc, res.output[-2000:])
    line = str(exc)
    assert "\n" not in line and re.search(pattern, line), line
    assert "Traceback" not in res.output


def _commands(proto, db):
    return {
        "export": ("export", "--db", db),
        "report": ("report", "--db", db),
        "status": ("status", "--db", db, "--trials"),
        "run": ("run", str(proto), "--db", db, "--operator", "ann"),
    }


CASES = [
    # (name, SQL, the line's pattern, commands that read the value)
    (
        "outcome_tags",
        "UPDATE outcomes SET tags = 'not json' WHERE trial_id = :tagged",
        r"t\.db: outcome \d+: tags is not JSON",
        ("export", "run"),
    ),
    (
        "trial_tags",
        "UPDATE trials SET tags = 'no_grasp' WHERE id = :tagged",
        r"t\.db: trial {tagged}: tags is not JSON",
        ("report",),
    ),
    (
        "stage_cache",
        "UPDATE trials SET stages = '[[\"picked_correct\",tr' WHERE id = :staged",
        r"t\.db: trial {staged}: stages is not JSON",
        ("report",),
    ),
    (
        "stage_cache_shape",
        "UPDATE trials SET stages = '[[\"picked_correct\"]]' WHERE id = :staged",
        r"t\.db: trial {staged}: stages is not a list of \[stage, passed\] pairs",
        ("report",),
    ),
    (
        "event_payload",
        "UPDATE events SET payload = '{bad' WHERE kind = 'created'",
        r"t\.db: event \d+: payload is not JSON",
        ("report",),
    ),
    (
        "outcome_time",
        "UPDATE outcomes SET started_at = 'yesterday' WHERE trial_id = :tagged",
        r"t\.db: outcome \d+: started_at is not an ISO date and time",
        ("export", "run"),
    ),
    (
        "trial_time",
        "UPDATE trials SET ended_at = 'later' WHERE id = :tagged",
        r"t\.db: trial {tagged}: ended_at is not an ISO date and time",
        ("report", "status", "run"),
    ),
    (
        "lock_time",
        (
            "INSERT INTO locks (campaign_id, holder, host, pid, heartbeat, token, expires_at)"
            " VALUES (1, 'bob', 'elsewhere', 1, 'noon', 'tok', 'soon')"
        ),
        r"t\.db: lock of campaign 1: (heartbeat|expires_at) is not an ISO date and time",
        ("run",),
    ),
    (
        "claim_time",
        (
            "INSERT INTO cell_claims (campaign_id, task, first_seq, station, token, host,"
            " pid, claimed_at, expires_at) VALUES (1, 'ring', 0, 's1', 'tok', 'elsewhere',"
            " 1, 'noon', 'soon')"
        ),
        r"t\.db: cell claim \d+: (claimed_at|expires_at) is not an ISO date and time",
        ("run", "status"),
    ),
]


@pytest.mark.parametrize("name, sql, pattern, commands", CASES, ids=[c[0] for c in CASES])
def test_tampered_value_is_one_line_naming_row_and_column(scored, name, sql, pattern, commands):
    proto, db, staged, tagged = scored
    params = {k: v for k, v in (("staged", staged), ("tagged", tagged)) if f":{k}" in sql}
    tamper(db, sql, **params)
    pattern = pattern.replace("{staged}", str(staged)).replace("{tagged}", str(tagged))
    every = _commands(proto, db)
    for command in commands:
        assert_one_line(invoke(*every[command]), pattern)


def test_untampered_database_reads_as_before(scored):
    """The scan runs only on a failure: the same commands succeed on the untouched rows."""
    proto, db, _, _ = scored
    for args in _commands(proto, db).values():
        res = invoke(*args)
        assert res.exception is None or isinstance(res.exception, SystemExit), res.exception
        assert res.exit_code == 0, res.output[-2000:]


def test_a_failure_that_is_not_tampering_is_raised_unchanged(scored, monkeypatch):
    """A bug of ours stays a traceback (the scan finds every value as evo0-eval wrote it)."""
    from evo0_eval.transfer import exporter

    _, db, _, _ = scored

    def broken(rows, out):
        raise KeyError("a bug")

    monkeypatch.setattr(exporter, "write_csv", broken)
    res = invoke("export", "--db", db)
    assert isinstance(res.exception, KeyError), res.exception


@pytest.mark.parametrize(
    "column, value", [("tags", "no_grasp"), ("stages", '[["picked_correct",tr')]
)
def test_tampered_caches_on_either_database(tmp_path, db_url, column, value):
    """The trial caches are text on PostgreSQL too (its JSON and timestamp columns refuse
    such values themselves): the same line, from the same scan, on both dialects."""
    _, db, staged, tagged = _scored(tmp_path, db_url)
    trial = staged if column == "stages" else tagged
    tamper(db, f"UPDATE trials SET {column} = :v WHERE id = :t", v=value, t=trial)
    res = invoke("report", "--db", db)
    assert_one_line(res, rf": trial {trial}: {column} is not JSON")
