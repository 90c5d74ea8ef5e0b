"""Hostile import files: each is refused with one `FILE:LINE: message`, exit 1, no traceback,
and the store keeps exactly what it had (all or nothing), whatever the file does."""

from __future__ import annotations

import json
import re

import pytest
from sqlalchemy import func, select

from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.transfer import records
from tests.conftest import PROTOCOLS, cli_process
from tests.report.conftest import invoke

PROTOCOL = str(PROTOCOLS / "realworld.yaml")
HEAD = "task,policy,success,notes\n"
ROW = "peg_in_hole,evo0,n,\n"
DEEP = 100_000

# (name, file suffix, content, line named in the error, text of the error)
CASES = [
    (
        "quote runs to end of file",
        "csv",
        HEAD + ROW + 'peg_in_hole,pi0,y,"oops\n' + ROW * 2,
        3,
        "unterminated quote starting here",
    ),
    (
        "quote closed by a later quoted note",
        "csv",
        HEAD + 'peg_in_hole,pi0,y,"oops\n' + ROW + 'peg_in_hole,pi0,n,"quoted"\n',
        2,
        "unterminated quote starting here",
    ),
    (
        "quote closed cleanly by a later note",
        "csv",
        HEAD + 'peg_in_hole,pi0,y,"oops\n' + ROW + 'peg_in_hole,pi0,n,a 5"\n',
        2,
        "line 3, inside the quoted notes, is a row of its own",
    ),
    (
        "quote swallows rows into a non-text column",
        "csv",
        HEAD + 'peg_in_hole,"pi0,y,ok\npeg_in_hole,evo0",n,x\n',
        2,
        "unterminated quote starting here",
    ),
    (
        "quote swallows rows past the field limit",
        "csv",
        HEAD + 'peg_in_hole,pi0,y,"oops\n' + ROW * 8000,
        2,
        "unterminated quote starting here?",
    ),
    (
        "stray quote inside a value",
        "csv",
        HEAD + 'peg_in_hole,"pi0"x,y,\n',
        2,
        "followed by more text",
    ),
    (
        "duplicate header",
        "csv",
        "task,policy,success,success\npeg_in_hole,pi0,y,n\n",
        1,
        "column 'success' appears twice",
    ),
    (
        "misspelt header",
        "csv",
        "task,policy,sucess\npeg_in_hole,pi0,y\n",
        1,
        "unknown column 'sucess'",
    ),
    (
        "value under no header",
        "csv",
        "task,policy,success,\npeg_in_hole,pi0,y,lost\n",
        2,
        "a column with no header",
    ),
    ("short row", "csv", HEAD + ROW + "peg_in_hole,pi0\n", 3, "too few values: 2 where"),
    ("long row", "csv", HEAD + "peg_in_hole,pi0,y,,extra\n", 2, "too many values: 5 where"),
    (
        "field over the CSV limit",
        "csv",
        HEAD + "peg_in_hole,pi0,y," + "x" * 131_073 + "\n",
        2,
        "longer than 131072 characters",
    ),
    (
        "5000-digit ring score",
        "csv",
        "task,policy,score\ncentering,pi0," + "9" * 5000 + "\n",
        2,
        "ring score must be an integer 0..5, not '99999",
    ),
    (
        "Unicode digit ring score",
        "csv",
        "task,policy,score\ncentering,pi0,\u0663\n",
        2,
        "ring score must be an integer",
    ),
    (
        "latin-1",
        "csv",
        (HEAD + "peg_in_hole,pi0,y,café\n").encode("latin-1"),
        2,
        "not UTF-8 (byte 0xe9 at column 22)",
    ),
    (
        "cp1252 quotes",
        "csv",
        (HEAD + ROW + "peg_in_hole,pi0,y,“ok”\n").encode("cp1252"),
        3,
        "not UTF-8 (byte 0x93",
    ),
    ("UTF-16 with a BOM", "csv", (HEAD + ROW).encode("utf-16"), 1, "UTF-16 text"),
    ("UTF-16 without a BOM", "csv", (HEAD + ROW).encode("utf-16-le"), 1, "a NUL byte"),
    ("binary", "csv", b"task,policy\n\x89PNG\x00\x01\x02", 2, "a NUL byte: binary data"),
    (
        "JSON nested deeply",
        "jsonl",
        '{"task": "peg_in_hole", "policy": "pi0", "success": true}\n'
        + '{"notes": '
        + "[" * DEEP
        + "]" * DEEP
        + "}\n",
        2,
        "nested too deeply",
    ),
    (
        "JSON nested a little",
        "jsonl",
        '{"task": "peg_in_hole", "policy": "pi0", "notes": [[["x"]]]}\n',
        1,
        "notes must be text or a number, not a JSON array",
    ),
    (
        "JSON 5000-digit integer",
        "jsonl",
        '{"task": "centering", "policy": "pi0", "score": ' + "9" * 5000 + "}\n",
        1,
        "a number with too many digits",
    ),
    ("JSON array line", "jsonl", "[1, 2]\n", 1, "each line must be a JSON object"),
    (
        "JSON NaN",
        "jsonl",
        '{"task": "peg_in_hole", "policy": "pi0", "success": NaN}\n',
        1,
        "NaN is not a value",
    ),
    (
        "JSON unknown key",
        "jsonl",
        '{"task": "peg_in_hole", "policy": "pi0", "sucess": 1}\n',
        1,
        "unknown column 'sucess'",
    ),
    (
        "JSON tags of objects",
        "jsonl",
        '{"task": "peg_in_hole", "policy": "pi0", "success": "n", "tags": [{}]}\n',
        1,
        "each of tags must be short text",
    ),
    (
        "JSON duplicate key",
        "jsonl",
        '{"task": "peg_in_hole", "policy": "pi0", "success": "y", "success": "n"}\n',
        1,
        "key 'success' appears twice",
    ),
    (
        "time zone out of range",
        "csv",
        "task,policy,success,started_at\npeg_in_hole,pi0,y,9999-12-31T23:59:59-23:59\n",
        2,
        "started_at is out of range in UTC",
    ),
    (
        "operator past the column",
        "csv",
        "task,policy,success,operator\npeg_in_hole,pi0,y," + "o" * 65 + "\n",
        2,
        "operator is longer than 64 characters",
    ),
    ("not JSON", "jsonl", '\n{"task": "peg_in_hole",\n', 2, "not JSON"),
    (
        "JSON latin-1",
        "jsonl",
        '{"task": "peg_in_hole", "notes": "é"}\n'.encode("latin-1"),
        1,
        "not UTF-8",
    ),
    ("empty file", "csv", "", 1, "no trials in the file"),
    ("header only", "csv", HEAD, 1, "no trials in the file"),
]


def _store_counts(db) -> tuple[int, int]:
    store = open_store(str(db), create=False)
    with store.session() as s:
        counts = (
            s.scalar(select(func.count()).select_from(m.Campaign)),
            s.scalar(select(func.count()).select_from(m.Trial)),
        )
    store.close()
    return counts


@pytest.fixture
def db(tmp_path, db_url):
    """A store that already holds one imported campaign of two trials."""
    good = tmp_path / "good.csv"
    good.write_text(HEAD + ROW + "peg_in_hole,pi0,y,fine\n")
    path = db_url
    res = invoke("import", str(good), "--protocol", PROTOCOL, "--db", str(path))
    assert res.returncode == 0, res.stderr
    assert "2 rows read from 3 lines (1 header)" in res.stdout
    return path


def _write(tmp_path, suffix: str, content: str | bytes):
    f = tmp_path / f"hostile.{suffix}"
    if isinstance(content, str):
        content = content.encode("utf-8")
    f.write_bytes(content)
    return f


def _located(stderr: str, f) -> list[str]:
    return [ln for ln in stderr.splitlines() if f"{f}:" in ln]


@pytest.mark.parametrize(
    ("suffix", "content", "line", "text"), [c[1:] for c in CASES], ids=[c[0] for c in CASES]
)
def test_hostile_file_is_one_located_line_and_imports_nothing(
    tmp_path, db, suffix, content, line, text
):
    f = _write(tmp_path, suffix, content)
    res = invoke("import", str(f), "--protocol", PROTOCOL, "--db", str(db))
    assert res.returncode == 1, res.stdout
    located = _located(res.stderr, f)
    assert len(located) == 1, res.stderr
    assert f"{f}:{line}: " in located[0] and text in located[0], located[0]
    assert len(located[0].split(f"{f}:{line}: ", 1)[1]) < 250  # never a hostile value whole
    assert "nothing was imported" in res.stderr
    assert _store_counts(db) == (1, 2)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["JSON nested deeply", "binary", "quote runs to end of file"])
def test_hostile_file_in_the_real_process_has_no_traceback(tmp_path, name):
    _name, suffix, content, line, text = next(c for c in CASES if c[0] == name)
    f = _write(tmp_path, suffix, content)
    db = tmp_path / "fresh.db"
    res = cli_process("import", str(f), "--protocol", PROTOCOL, "--db", str(db))
    assert res.returncode == 1 and "Traceback" not in res.stderr, res.stderr
    assert res.stderr.startswith(f"evo0-eval: error: {f}:{line}: ") and text in res.stderr
    assert not db.exists()


def test_not_a_regular_file_is_refused(tmp_path, db):
    folder = tmp_path / "folder.csv"
    folder.mkdir()
    res = invoke("import", str(folder), "--protocol", PROTOCOL, "--db", str(db))
    assert res.returncode == 1 and f"{folder}: not a regular file" in res.stderr
    assert _store_counts(db) == (1, 2)


def test_every_bad_row_is_reported_not_only_the_first(tmp_path, db):
    f = _write(
        tmp_path,
        "csv",
        HEAD + "peg_in_hole,pi0\n" + ROW + "peg_in_hole,pi0,y,,x\n" + "drawer,pi0,y,\n",
    )
    res = invoke("import", str(f), "--protocol", PROTOCOL, "--db", str(db))
    assert re.findall(rf"{re.escape(str(f))}:(\d+): ", res.stderr) == ["2", "4", "5"]
    assert _store_counts(db) == (1, 2)


def test_legitimate_multiline_notes_and_blank_lines_are_counted(tmp_path, db):
    f = _write(
        tmp_path, "csv", HEAD + 'peg_in_hole,pi0,y,"two, or\nlines, a, b"\n\n' + ROW + ",,,\n"
    )
    res = invoke("import", str(f), "--protocol", PROTOCOL, "--db", str(db))
    assert res.returncode == 0, res.stderr
    assert (
        "2 rows read from 6 lines (1 header, 1 line breaks inside quoted values, 2 blank)"
        in res.stdout
    )
    rows = [
        json.loads(x)
        for x in invoke(
            "export", "--db", str(db), "--campaign", "2", "--format", "jsonl"
        ).stdout.splitlines()
    ]
    assert [r["notes"] for r in rows] == ["two, or\nlines, a, b", ""]


def test_a_file_of_bad_rows_reports_the_first_and_counts_the_rest(tmp_path, db):
    f = _write(tmp_path, "csv", HEAD + "drawer,pi0,y,\n" * 5000)
    res = invoke("import", str(f), "--protocol", PROTOCOL, "--db", str(db))
    assert res.returncode == 1 and len(_located(res.stderr, f)) == 20
    assert "... and 4980 more" in res.stderr
    assert _store_counts(db) == (1, 2)


def test_row_count_is_bounded(tmp_path, db, monkeypatch):
    monkeypatch.setattr(records, "MAX_ROWS", 3)
    f = _write(tmp_path, "jsonl", '{"task": "peg_in_hole", "policy": "pi0", "success": "y"}\n' * 5)
    res = invoke("import", str(f), "--protocol", PROTOCOL, "--db", str(db))
    assert res.returncode == 1 and f"{f}:4: more than 3 rows" in res.stderr
    assert _store_counts(db) == (1, 2)
