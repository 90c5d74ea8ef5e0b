"""End to end through the CLI: `evo0-eval run PROTOCOL --backend sim`."""

from __future__ import annotations

import sqlite3

import pytest

from tests.backends.sim.conftest import write_protocol
from tests.conftest import PROTOCOLS, cli

pytestmark = [pytest.mark.sim, pytest.mark.slow]


def test_smoke_campaign_runs_every_task_and_disturbance(tmp_path):
    db = tmp_path / "smoke.db"
    res = cli(
        "run",
        str(PROTOCOLS / "sim" / "smoke.yaml"),
        "--backend",
        "sim",
        "--db",
        str(db),
        "--workers",
        "2",
        timeout=240,
    )
    assert res.returncode == 0, res.stderr
    assert "64 scored, 0 invalid, 0 pending" in res.stdout + res.stderr
    assert "pi0 ← scripted:noisy?lateral_mm=1&depth_mm=10&seed=1 (test double)" in res.stdout
    con = sqlite3.connect(db)
    cells = con.execute(
        "select count(distinct task || coalesce(condition,'') || "
        "coalesce(level,'')) from trials where status='done'"
    ).fetchone()[0]
    operators = {r[0] for r in con.execute("select operator from outcomes")}
    stages = con.execute("select count(*) from outcome_stages").fetchone()[0]
    assert cells == 16 and operators == {"sim"} and stages == 2 * 4  # distractor: 4 trials


def test_command_line_binding_wins_and_bad_ids_are_one_line(tmp_path):
    path = write_protocol(tmp_path, ("centering",), trials=2)
    db = tmp_path / "o.db"
    res = cli(
        "run", str(path), "--backend", "sim", "--db", str(db), "--policy", "pi0=scripted:oracle"
    )
    assert res.returncode == 0, res.stderr
    bindings = {r for r in sqlite3.connect(db).execute("select policy, binding from trials")}
    assert bindings == {("pi0", "scripted:oracle"), ("evo0", "scripted:oracle")}
    bad = cli(
        "run",
        str(path),
        "--backend",
        "sim",
        "--db",
        str(db),
        "--new",
        "--policy",
        "pio=scripted:oracle",
    )
    assert bad.returncode == 1 and "did you mean 'pi0'" in bad.stderr
    assert len(bad.stderr.strip().splitlines()) == 1


def test_protocol_without_sim_blocks_is_refused_before_any_write(tmp_path):
    from tests.conftest import PROTOCOLS

    db = tmp_path / "t.db"
    r = cli("run", str(PROTOCOLS / "realworld.yaml"), "--backend", "sim", "--db", str(db))
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert f"{PROTOCOLS / 'realworld.yaml'}:" in r.stderr and "has no sim block" in r.stderr
    assert not db.exists()
