"""The column path of `import` (transfer/columns.py) must give exactly the row path's batch,
and decline every file it cannot check exactly as the row path would."""

from __future__ import annotations

import csv
import io
import json
import random
from datetime import datetime, timedelta

import pytest
from sqlalchemy import select

from evo0_eval.protocol.loader import load_protocol
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import bulk_pieces
from evo0_eval.transfer import columns, importer
from evo0_eval.transfer.importer import ImportErrors, check_file
from evo0_eval.transfer.records import Source
from tests.conftest import PROTOCOLS
from tests.report.conftest import invoke

ROBUSTNESS = PROTOCOLS / "robustness.yaml"
HEADER = (
    "task",
    "condition",
    "level",
    "initial",
    "policy",
    "code",
    "status",
    "success",
    "score",
    "stages",
    "tags",
    "notes",
    "operator",
    "started_at",
    "ended_at",
    "binding",
    "artifact",
    "invalid_reason",
    "station",
)
T0 = datetime(2025, 7, 1, 9, 0, 0)


def _random_file(path, rng: random.Random, *, header=HEADER) -> None:
    """Valid rows of every kind the protocol has (binary, staged; done, pending, invalid
    with replacements), with quoted commas, export's leading ', codes, times, spaces."""
    protocol = load_protocol(ROBUSTNESS).protocol
    rows = []
    for cell in protocol.cells():
        labels = cell.task.initial_labels()
        stages = list(cell.score.stage_names())
        for policy in protocol.policies.all:
            for i in rng.sample(range(len(labels)), rng.randint(1, len(labels))):
                status = rng.choice(["done"] * 6 + ["pending", "invalid"])
                row = dict.fromkeys(HEADER, "")
                row.update(
                    task=cell.task.id,
                    condition=cell.key.condition or "",
                    level=cell.key.level or "",
                    initial=f" {labels[i]}",
                    policy=policy,
                    status=status if rng.random() < 0.7 else "",
                )
                if row["status"] == "":
                    status = "done"
                if status != "pending" and (status == "done" or rng.random() < 0.5):
                    ok = [rng.random() < 0.6 for _ in stages] or [rng.random() < 0.5]
                    if stages:
                        ok = [all(ok[: k + 1]) for k in range(len(ok))]
                        row["stages"] = ",".join(
                            f"{n}={'y' if v else 'n'}" for n, v in zip(stages, ok)
                        )
                    else:
                        row["success"] = rng.choice(["y", "n", "yes", " N"])
                    row["tags"] = rng.choice(["", "no_grasp", "no_grasp,collision"])
                    row["notes"] = rng.choice(["", "slipped, then held", "'=1+1", 'a "q"'])
                    row["operator"] = rng.choice(["", "ann", "'@bob"])
                    row["station"] = rng.choice(["", "left"])
                    if rng.random() < 0.5:
                        start = T0 + timedelta(seconds=rng.randint(0, 10**6))
                        row["started_at"] = f" {start.isoformat()}"
                        row["ended_at"] = (start + timedelta(seconds=41.5)).isoformat()
                row["code"] = rng.choice(["", " ", f"C{rng.randint(0, 99999)} "])
                row["binding"] = rng.choice(["", "scripted:noisy?depth_mm=20"])
                row["invalid_reason"] = "e-stop" if status == "invalid" else ""
                rows.append(row)
                if status == "invalid":  # its replacement, same initial condition
                    rows.append(
                        {
                            **row,
                            "status": "done",
                            "success": "y",
                            "stages": "",
                            "invalid_reason": "",
                        }
                        if not stages
                        else {
                            **row,
                            "status": "done",
                            "invalid_reason": "",
                            "stages": ",".join(f"{n}=y" for n in stages),
                        }
                    )
    rng.shuffle(rows)
    out = io.StringIO()
    w = csv.writer(out)
    w.writerow(header)
    w.writerows([[r[k] for k in header] for r in rows])
    path.write_text(out.getvalue())


def rows_only(mp) -> None:
    """Every reading of a file goes the row path (the column path declines at once)."""

    def declined(*_a):
        raise columns.Declined

    mp.setattr(columns, "check_columns", lambda *a: None)
    mp.setattr(columns, "column_chunks", declined)


def _by_rows(path, protocol, monkeypatch):
    with monkeypatch.context() as mp:
        rows_only(mp)
        return check_file(path, protocol)[0]


def _trials(batch) -> list[tuple]:
    return list(
        zip(
            batch.trial_shapes(),
            batch.initial_index,
            batch.code or [None] * len(batch),
            batch.started_at or [None] * len(batch),
            batch.ended_at or [None] * len(batch),
        )
    )


@pytest.mark.parametrize("seed", range(6))
def test_the_column_path_gives_the_row_paths_batch(tmp_path, seed, monkeypatch):
    f = tmp_path / "t.csv"
    _random_file(f, random.Random(seed))
    protocol = load_protocol(ROBUSTNESS).protocol
    fast = columns.check_columns(Source(f), importer._CellIndex(protocol))
    assert fast is not None  # a clean file takes the column path
    slow = _by_rows(f, protocol, monkeypatch)
    assert _trials(fast) == _trials(slow)
    assert fast.initials_recorded and slow.initials_recorded


DECLINED = {
    "blank line": "task,policy,initial,success\npeg_in_hole,pi0,1,y\n\npeg_in_hole,evo0,1,n\n",
    "line break in a note": 'task,policy,initial,success,notes\npeg_in_hole,pi0,1,y,"a\nb"\n',
    "no initial column": "task,policy,success\npeg_in_hole,pi0,y\n",
    "a blank initial": "task,policy,initial,success\npeg_in_hole,pi0,1,y\npeg_in_hole,pi0,,n\n",
    "a time zone": "task,policy,initial,success,started_at\npeg_in_hole,pi0,1,y,"
    "2025-07-01T09:00:00+02:00\n",
    "a bad row": "task,policy,initial,success\npeg_in_hole,pi9,1,y\n",
    "a repeated initial": "task,policy,initial,success\npeg_in_hole,pi0,1,y\npeg_in_hole,pi0,1,n\n",
    "a short row": "task,policy,initial,success\npeg_in_hole,pi0,1\n",
    "a long code": "task,policy,initial,success,code\npeg_in_hole,pi0,1,y,C2345678901234567\n",
    "an unknown initial": "task,policy,initial,success\npeg_in_hole,pi0,99,y\n",
}


@pytest.mark.parametrize("name", DECLINED)
def test_the_column_path_declines_what_only_the_row_path_checks(tmp_path, name, monkeypatch):
    f = tmp_path / "t.csv"
    f.write_text(DECLINED[name])
    protocol = load_protocol(PROTOCOLS / "realworld.yaml").protocol
    assert columns.check_columns(Source(f), importer._CellIndex(protocol)) is None
    try:
        got = _trials(check_file(f, protocol)[0])
    except ImportErrors as exc:
        got = str(exc)
    try:
        want = _trials(_by_rows(f, protocol, monkeypatch))
    except ImportErrors as exc:
        want = str(exc)
    assert got == want


def _db_rows(db: str, campaign: int) -> list[tuple]:
    store = open_store(db, create=False)
    t, o = m.Trial, m.Outcome
    with store.session() as s:
        return [
            tuple(r)
            for r in s.execute(
                select(
                    t.seq,
                    t.task,
                    t.condition,
                    t.level,
                    t.initial,
                    t.initial_index,
                    t.policy,
                    t.code,
                    t.pair,
                    t.status,
                    t.invalid_reason,
                    t.success,
                    t.score,
                    t.operator,
                    t.started_at,
                    t.ended_at,
                    t.binding,
                    o.success,
                    o.score,
                    o.tags,
                    o.notes,
                    o.operator,
                    o.started_at,
                    o.ended_at,
                    o.station,
                    t.replaces_id.is_not(None),
                )
                .outerjoin(o, o.id == t.outcome_id)
                .where(t.campaign_id == campaign)
                .order_by(t.seq)
            )
        ]


def test_both_paths_store_the_same_trials(tmp_path, db_url, monkeypatch):
    """Through the bulk insert too (both backends): the column path streamed in pieces of
    16 rows (replacements and pairs across pieces), the row path in one; the database
    writes the codes of a big import (I + hex seq) beside the file's own."""
    f = tmp_path / "t.csv"
    _random_file(f, random.Random(7))
    monkeypatch.setattr(bulk_pieces, "DRAWN_CODES_MAX", 5)
    with monkeypatch.context() as mp:
        mp.setattr(columns, "CHUNK", 16)
        res = invoke("import", str(f), "--protocol", str(ROBUSTNESS), "--db", db_url)
        assert res.returncode == 0, res.stderr
    with monkeypatch.context() as mp:
        rows_only(mp)
        res = invoke("import", str(f), "--protocol", str(ROBUSTNESS), "--db", db_url)
        assert res.returncode == 0, res.stderr
    first, second = _db_rows(db_url, 1), _db_rows(db_url, 2)
    assert first == second and len(first) > 100
    with open(f, newline="") as fh:
        given = [r["code"].strip() for r in csv.DictReader(fh)]
    assert [row[7] for row in first] == [c or f"I{seq:x}" for seq, c in enumerate(given)]
    assert any(row[-1] for row in first)  # replacements were linked
    report = [
        json.loads(
            invoke(
                "report", "--db", db_url, "--campaign", c, "--format", "json", "--out", "-"
            ).stdout
        )["cells"]
        for c in ("1", "2")
    ]
    assert report[0] == report[1]


def _catalog(url: str) -> tuple:
    import psycopg

    with psycopg.connect(url.replace("postgresql+psycopg://", "postgresql://")) as con:
        indexes = con.execute(
            "SELECT indexname, indexdef FROM pg_indexes WHERE schemaname = 'public' ORDER BY 1"
        ).fetchall()
        keys = con.execute(
            "SELECT conrelid::regclass::text, conname, pg_get_constraintdef(oid) "
            "FROM pg_constraint WHERE contype IN ('f', 'u', 'p') "
            "ORDER BY 1, 2"
        ).fetchall()
    return indexes, keys


def test_postgresql_rebuilds_every_index_and_key_it_dropped(tmp_path, pg_url):
    """A big import (at least what the tables hold) drops and rebuilds the indexes and
    foreign keys; a smaller one after it inserts with them in place. Either way the
    catalog is as the migrations left it."""
    before = _catalog(pg_url)
    big, small = tmp_path / "big.csv", tmp_path / "small.csv"
    _random_file(big, random.Random(1))
    lines = big.read_text().splitlines(keepends=True)
    small.write_text("".join(lines[:11]))
    for f in (big, small):
        res = invoke("import", str(f), "--protocol", str(ROBUSTNESS), "--db", pg_url)
        assert res.returncode == 0, res.stderr
        assert _catalog(pg_url) == before
    assert [len(_db_rows(pg_url, c)) for c in (1, 2)] == [len(lines) - 1, 10]


@pytest.mark.parametrize(
    "text",
    [
        "'=a",
        "x\n'-1",
        "a,'+b",
        'a,"\'@b"',
        "a'=b",
        "it's",
        "'x",
        "a,''=b",
        "a\r\n'\tb",
        "",
        "''",
        "a\n,'\rb",
        "'",
        "a,'",
    ],
)
def test_export_quoted_is_the_line_start_or_separator_rule(text):
    """The literal-led scan finds exactly what the anchored pattern did: a ' before a
    formula trigger at a line start, after a comma or after a quote."""
    import re

    from evo0_eval.report.render.escape import CSV_TRIGGERS

    anchored = re.compile("(?:^|[,\"])'[" + re.escape("".join(CSV_TRIGGERS)) + "]", re.M)
    assert columns.export_quoted(text) == (anchored.search(text) is not None)
