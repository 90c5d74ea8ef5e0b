"""Two stations complete one campaign together through the real CLI (scripted stdin), on
SQLite and a real PostgreSQL: status shows who holds what (no policies while blinded), a
plain run is refused while they run, export names each score's station and the report's
station-stratified CMH equals statsmodels' on the stored counts."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import re
import subprocess
import sys
import time

import pytest
from sqlalchemy import text

from tests.conftest import cli, db_connect, write

PROTOCOL = """\
name: twostations
version: 1
seed: 11
policies: {baseline: pi0, compare: [evo0]}
analysis: {stratify: station}
tasks:
  - {id: pick, title: Pick, instruction: pick it, trials: 2, setup: "sticker {initial}"}
  - {id: place, title: Place, instruction: place it, trials: 2, setup: "sticker {initial}"}
"""


def answers(outcomes: str) -> str:
    """Scripted input for binary trials: rollout done, success y/n, (tags,) empty notes."""
    return "".join("\ny\n\n" if o == "y" else "\nn\n\n\n" for o in outcomes)


def _station(proto, db: str, name: str) -> subprocess.Popen:
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "evo0_eval",
            "run",
            str(proto),
            "--db",
            db,
            "--station",
            name,
            "--operator",
            name,
        ],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        bufsize=1,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


def _read_until(proc, needle: str, limit_s: float = 60) -> list[str]:
    lines, deadline = [], time.time() + limit_s
    while time.time() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if needle in line:
            return lines
    raise AssertionError(f"never saw {needle!r}; got {''.join(lines)[-800:]}")


@pytest.mark.slow
def test_two_stations_complete_a_campaign_together(tmp_path, db_url):
    proto = write(tmp_path / "two.yaml", PROTOCOL)
    s1 = _station(proto, db_url, "north")
    try:
        s1.stdin.write(answers("y"))
        got = "".join(_read_until(s1, "Saved."))
        held = re.search(r"Station north: cell (\w+)", got).group(1)
        other = "place" if held == "pick" else "pick"

        r = cli("status", "--db", db_url, "--format", "json")
        stations = json.loads(r.stdout)["stations"]
        assert [(x["station"], x["cell"]["task"], x["pending"]) for x in stations] == [
            ("north", held, 3)
        ]
        table = cli("status", "--db", db_url).stdout
        assert "north" in table and "pi0" not in r.stdout + table and "evo0" not in table

        plain = cli("run", str(proto), "--db", db_url, input=answers("y"))
        assert plain.returncode == 1 and "being run by station(s) north" in plain.stderr
        assert len(plain.stderr.strip().splitlines()) == 1 and "Traceback" not in plain.stderr

        s2 = cli(
            "run",
            str(proto),
            "--db",
            db_url,
            "--station",
            "south",
            "--operator",
            "south",
            input=answers("ynyn" + "y" * 4),
        )
        assert s2.returncode == 0, s2.stderr
        assert f"Station south: cell {other}" in s2.stdout
        assert "Station south: no free cell left for it; 3 trial(s) pending" in s2.stdout
        assert "evo0" not in s2.stdout and "pi0" not in s2.stdout

        s1.stdin.write(answers("nyn"))
        s1.stdin.close()
        assert "Campaign 1 is complete." in "".join(_read_until(s1, "complete"))
        assert s1.wait(timeout=60) == 0
    finally:
        if s1.poll() is None:
            s1.kill()
        s1.wait()
        for pipe in (s1.stdin, s1.stdout, s1.stderr):
            with contextlib.suppress(OSError):  # a killed station's stdin may be broken
                pipe.close()
    assert json.loads(cli("status", "--db", db_url, "--format", "json").stdout)["stations"] == []

    export = cli("export", "--db", db_url, "--format", "csv", "--out", "-")
    rows = list(csv.DictReader(io.StringIO(export.stdout)))
    assert {(r["task"], r["station"]) for r in rows} == {(held, "north"), (other, "south")}
    _check_stratified_cmh(db_url)

    (tmp_path / "export.csv").write_text(export.stdout)  # stations survive an import
    moved = str(tmp_path / "moved.db")
    r = cli("import", str(tmp_path / "export.csv"), "--protocol", str(proto), "--db", moved)
    assert r.returncode == 0, r.stderr
    again = cli("export", "--db", moved, "--format", "csv", "--out", "-")
    assert {(r["task"], r["station"]) for r in csv.DictReader(io.StringIO(again.stdout))} == {
        (held, "north"),
        (other, "south"),
    }


def _check_stratified_cmh(db_url: str) -> None:
    import numpy as np
    from statsmodels.stats.contingency_tables import StratifiedTable

    with db_connect(db_url) as c:
        got = c.execute(
            text(
                "SELECT o.station, t.policy, SUM(CASE WHEN o.success THEN 1 ELSE 0 END), COUNT(*) "
                "FROM trials t JOIN outcomes o ON o.id = t.outcome_id GROUP BY o.station, t.policy"
            )
        ).all()
    by = {(st, pol): (int(k), int(n)) for st, pol, k, n in got}
    tables = []
    for st in ("north", "south"):
        (k1, n1), (k0, n0) = by[(st, "evo0")], by[(st, "pi0")]
        tables.append(np.array([[k1, n1 - k1], [k0, n0 - k0]], dtype=float))
    informative = [t for t in tables if t.sum(axis=0).min() > 0]
    report = json.loads(cli("report", "--db", db_url, "--format", "json", "--out", "-").stdout)
    line = next(n for n in report["notes"] if "station-stratified CMH" in n)
    assert "evo0 vs pi0 (stations: north, south)" in line
    # statsmodels' corrected test without its missing guard: the uncorrected statistic is
    # sum^2 / var, the corrected one (max(0, |sum| - 1/2))^2 / var (Mantel & Haenszel 1959)
    from scipy.stats import chi2

    st = StratifiedTable(informative)
    total = sum(t[0, 0] - t[0].sum() * t[:, 0].sum() / t.sum() for t in informative)
    var = total**2 / st.test_null_odds(correction=False).statistic if total else 1.0
    expected = chi2.sf(max(0.0, abs(total) - 0.5) ** 2 / var, 1) if total else 1.0
    assert f"p = {expected:.4g}" in line


def test_station_flag_mistakes_are_one_line(tmp_path):
    proto = write(tmp_path / "two.yaml", PROTOCOL)
    db = str(tmp_path / "t.db")
    for args, needle in (
        (["--station", "n", "--tasks", "pick,wipe"], "unknown task 'wipe'"),
        (["--tasks", "pick"], "--tasks restricts a station; add --station"),
        (["--station", "x" * 65], "a station name is 1 to 64 printable"),
    ):
        r = cli("run", str(proto), "--db", db, *args, input="")
        assert r.returncode != 0 and needle in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
