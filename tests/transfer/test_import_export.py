"""export -> import -> export reproduces a campaign (CSV and JSON Lines); import checks every
row against the protocol and imports nothing when any row is bad."""

from __future__ import annotations

import csv
import json
from datetime import datetime, timedelta

import pytest
from sqlalchemy import func, select

from evo0_eval.protocol.loader import load_protocol
from evo0_eval.scoring import Outcome
from evo0_eval.store.reads import blinding_rows
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import bulk, invalidation, lifecycle, lookups, outcome_versions
from evo0_eval.transfer.exporter import COLUMNS, EXPORT_COLUMNS
from evo0_eval.transfer.importer import ImportErrors, validate_file
from tests.conftest import PROTOCOLS, cli, write
from tests.report.conftest import invoke

NOTE = "=cmd|' /C calc'!A0 <b>\"quoted\", comma\nsecond line"
T0 = datetime(2025, 7, 1, 9, 0, 0)


def _robustness_campaign(db: str) -> None:
    """Staged, binary, invalid and pending trials with tags, hostile notes and times."""
    store = open_store(db)
    with store.session() as s:
        camp = lifecycle.create_campaign(s, load_protocol(PROTOCOLS / "robustness.yaml"))
        for i, t in enumerate(lookups.pending_trials(s, camp.id)):
            if t.level == "up_15mm":
                continue
            if t.level == "tilt_up_10deg" and t.initial_index == 0:
                invalidation.invalidate(s, t, "e-stop: " + NOTE, "@op")
                continue
            if t.condition == "distractor":
                picked = t.initial_index % 2 == 0
                o = Outcome(
                    success=picked and t.policy == "evo0",
                    stages=(picked, picked and t.policy == "evo0"),
                    tags=("wrong_object",) if not picked else (),
                    notes=NOTE,
                )
            else:
                o = Outcome(
                    success=t.initial_index % 3 == 0,
                    tags=("no_grasp", "collision") if t.initial_index % 3 else (),
                )
            outcome_versions.record_outcome(
                s,
                t,
                o,
                "=alice",
                T0 + timedelta(minutes=i),
                T0 + timedelta(minutes=i, seconds=40),
                binding="scripted:noisy?depth_mm=20" if t.policy == "pi0" else None,
                artifact=f"videos/{t.id}.mp4" if i % 7 == 0 else None,
            )
        blinding_rows.record_unblind(
            s, camp, "coordinator", "exported for analysis"
        )  # policies shown
    store.close()


KEEP = [c for c in COLUMNS if c not in ("campaign", "trial", "recorded_at", "replaces")]


def _rows(path, fmt):
    if fmt == "csv":
        with open(path, newline="") as f:
            return [{k: r[k] for k in KEEP} for r in csv.DictReader(f)]
    return [{k: r[k] for k in KEEP} for r in map(json.loads, open(path))]


def _replaces(path, fmt) -> list[tuple]:
    """(seq of the replacement, seq of the invalid trial it replaces), from trial ids."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh)) if fmt == "csv" else [json.loads(x) for x in fh]
    seq = {str(r["trial"]): r["seq"] for r in rows}
    return [(r["seq"], seq[str(r["replaces"])]) for r in rows if r["replaces"] not in ("", None)]


@pytest.mark.slow
@pytest.mark.parametrize("fmt", ["csv", "jsonl"])
def test_round_trip(tmp_path, fmt, db_url):
    db = db_url
    _robustness_campaign(db)
    first, second = tmp_path / f"a.{fmt}", tmp_path / f"b.{fmt}"
    res = invoke("export", "--db", db, "--format", fmt, "--out", str(first))
    assert res.returncode == 0, res.stderr
    res = invoke("import", str(first), "--protocol", str(PROTOCOLS / "robustness.yaml"), "--db", db)
    assert res.returncode == 0, res.stderr
    assert "into campaign 2" in res.stdout
    assert f"{first}: 222 rows read from " in res.stdout
    if fmt == "csv":  # 20 hostile notes and 2 invalid reasons hold one line break each
        assert "222 rows read from 245 lines (1 header, 22 line breaks inside" in res.stdout
    res = invoke("export", "--db", db, "--campaign", "2", "--format", fmt, "--out", str(second))
    assert res.returncode == 0, res.stderr
    a, b = _rows(first, fmt), _rows(second, fmt)
    assert len(a) == 222 and a == b
    replaced = [_replaces(p, fmt) for p in (first, second)]
    assert replaced[0] == replaced[1] and len(replaced[0]) == 2  # tilt_up: 2 policies
    statuses = {r["status"] for r in a}
    assert statuses == {"done", "pending", "invalid"}
    if fmt == "csv":
        noted = next(r for r in a if r["notes"])
        assert noted["notes"] == "'" + NOTE and noted["operator"] == "'=alice"
        assert next(r for r in a if r["stages"])["stages"].startswith("picked_correct=")
    reports = [
        json.loads(
            invoke("report", "--db", db, "--campaign", c, "--format", "json", "--out", "-").stdout
        )["cells"]
        for c in ("1", "2")
    ]
    assert reports[0] == reports[1]


@pytest.mark.slow
def test_export_to_stdout_is_one_row_per_trial(tmp_path, db_url):
    db = db_url
    _robustness_campaign(db)
    res = invoke("export", "--db", db, "--format", "jsonl")
    rows = [json.loads(line) for line in res.stdout.splitlines()]
    assert len(rows) == 222 and list(rows[0]) == list(EXPORT_COLUMNS)
    staged = next(r for r in rows if r["stages"])
    assert list(staged["stages"]) == ["picked_correct", "placed"]


BAD = """task,condition,level,initial,policy,success,score,notes
centering,,,1,pi0,,3,ok
peg_in_hole,,,1,pi9,y,,unknown policy
peg_in_hole,,,2,pi0,y,,"a note
over two lines"
centering,,,2,pi0,,9,ring out of range
peg_in_hole,,,2,pi0,n,,duplicate of line 4
transparent,,,1,evo0,maybe,,not y/n
drawer,,,1,evo0,y,,unknown task
can_shelf,,,11,evo0,y,,unknown initial
"""


def test_import_errors_name_every_bad_line_and_import_nothing(tmp_path):
    f = write(tmp_path / "bad.csv", BAD)
    db = tmp_path / "i.db"
    res = cli("import", str(f), "--protocol", str(PROTOCOLS / "realworld.yaml"), "--db", str(db))
    assert res.returncode == 1
    err = res.stderr
    for line, text in (
        (3, "unknown policy 'pi9'"),
        (6, "ring score must be in 0..5"),
        (7, "already on line 4"),
        (8, "success must be y or n"),
        (9, "unknown task 'drawer'"),
        (10, "unknown initial condition '11'"),
    ):
        found = [ln for ln in err.splitlines() if f"{f}:{line}: " in ln]
        assert len(found) == 1 and text in found[0], err
    assert f"{f}:2:" not in err and f"{f}:4:" not in err and "nothing was imported" in err
    assert not db.exists()


def test_failed_insert_leaves_no_trace(tmp_path, monkeypatch):
    f = write(tmp_path / "ok.csv", "task,policy,success\npeg_in_hole,pi0,y\npeg_in_hole,evo0,n\n")
    loaded = load_protocol(PROTOCOLS / "realworld.yaml")
    trials = validate_file(f, loaded.protocol)
    assert list(trials.initial_index) == [0, 0]  # initials assigned in file order
    store = open_store(str(tmp_path / "x.db"))

    def boom(*_a):
        raise RuntimeError("disk full")

    monkeypatch.setattr(bulk, "_advance_sequences", boom)  # after every row, before commit
    with store.session() as s, pytest.raises(RuntimeError):
        bulk.insert_campaign(s, loaded, trials, source=str(f))
    with store.session() as s:
        # the import turned SQLite's foreign-key checks off for its transaction only
        assert s.connection().exec_driver_sql("PRAGMA foreign_keys").scalar() == 1
        assert s.scalar(select(func.count()).select_from(m.Campaign)) == 0
        assert s.scalar(select(func.count()).select_from(m.Trial)) == 0
        assert s.scalar(select(func.count()).select_from(m.Outcome)) == 0


def test_a_driver_error_during_the_bulk_write_is_one_line(tmp_path, monkeypatch):
    """The rows go in through the driver itself: its errors (here a full disk) still leave
    the store as one-line UserErrors, and nothing is written."""
    import sqlite3

    from evo0_eval.errors import UserError

    f = write(tmp_path / "ok.csv", "task,policy,success\npeg_in_hole,pi0,y\n")
    loaded = load_protocol(PROTOCOLS / "realworld.yaml")
    trials = validate_file(f, loaded.protocol)
    store = open_store(str(tmp_path / "x.db"))

    def full(*_a):
        raise sqlite3.OperationalError("database or disk is full")

    monkeypatch.setattr(bulk.Transport, "column", full)
    with pytest.raises(UserError) as exc, store.session() as s:
        bulk.insert_campaign(s, loaded, trials, source=str(f))
    assert "full" in str(exc.value) and "\n" not in str(exc.value)
    with store.session() as s:
        assert s.scalar(select(func.count()).select_from(m.Campaign)) == 0


def test_jsonl_and_staged_rows_are_validated(tmp_path):
    rows = [
        {
            "task": "can_frontal",
            "condition": "distractor",
            "policy": "pi0",
            "stages": {"picked_correct": False, "placed": True},
        },
        {
            "task": "can_frontal",
            "condition": "distractor",
            "policy": "evo0",
            "stages": {"placed": True, "picked_correct": True},
        },
        {"task": "can_frontal", "condition": "position", "policy": "pi0", "success": True},
        {
            "task": "can_frontal",
            "condition": "base",
            "policy": "pi0",
            "success": True,
            "tags": ["sneezed"],
        },
    ]
    f = tmp_path / "s.jsonl"
    f.write_text("\n".join(json.dumps(r) for r in rows) + "\n")
    with pytest.raises(ImportErrors) as exc:
        validate_file(f, load_protocol(PROTOCOLS / "robustness.yaml").protocol)
    lines = exc.value.lines
    assert lines[0] == f"{f}:1: stage 'placed' cannot succeed when 'picked_correct' failed"
    assert lines[1].startswith(f"{f}:2: stage 'placed' where 'picked_correct' was expected")
    assert lines[2].startswith(f"{f}:3: no cell can_frontal/position/None")
    assert lines[3] == f"{f}:4: unknown failure tag 'sneezed'"
