"""Fail fast (issue 10 §4.1): one act() per policy before trial 1; K invalid in a row stop."""

from __future__ import annotations

import sqlite3

import pytest

from tests.backends.sim.conftest import write_protocol
from tests.conftest import cli

pytestmark = [pytest.mark.sim]


@pytest.mark.parametrize("mode", ["nan", "shape", "raise"])
def test_a_broken_policy_stops_before_anything_is_written(tmp_path, mode):
    path = write_protocol(tmp_path, ("centering",), trials=2)
    db = tmp_path / "f.db"
    res = cli(
        "run",
        str(path),
        "--backend",
        "sim",
        "--db",
        str(db),
        "--policy",
        f"pi0=scripted:faulty?mode={mode}&after=0",
    )
    assert res.returncode == 1
    lines = [line for line in res.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "failed its first act() before trial 1" in lines[0], res.stderr
    assert (
        not db.exists()
        or not sqlite3.connect(db)
        .execute("select name from sqlite_master where name='campaigns'")
        .fetchall()
        or sqlite3.connect(db).execute("select count(*) from campaigns").fetchone()[0] == 0
    )


@pytest.mark.slow
def test_consecutive_invalid_trials_stop_the_run(tmp_path):
    path = write_protocol(tmp_path, ("centering",), trials=6)
    db = tmp_path / "c.db"
    res = cli(
        "run",
        str(path),
        "--backend",
        "sim",
        "--db",
        str(db),
        "--policy",
        "pi0=scripted:faulty?mode=nan&after=2",
        "--max-consecutive-invalid",
        "2",
    )
    assert res.returncode == 1
    assert "stopped after 2 consecutive invalid trials of scripted:faulty" in res.stderr
    con = sqlite3.connect(db)
    statuses = dict(con.execute("select status, count(*) from trials group by status"))
    assert statuses["invalid"] == 2  # stopped at the second: the rest stay pending
    assert statuses["pending"] >= 6
    again = cli(
        "run", str(path), "--backend", "sim", "--db", str(db), "--policy", "pi0=scripted:oracle"
    )
    assert again.returncode == 0, again.stderr  # fixed: the campaign resumes
