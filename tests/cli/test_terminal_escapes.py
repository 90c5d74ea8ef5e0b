"""No raw terminal control sequence from a protocol or a database reaches a terminal (issue 26,
item 10): the `run`, `serve` and `import` lines that quote a protocol's name and version, the
lines of `amend` and `unblind`, error lines, and `export` to stdout. Rich output never parses
markup from such text. Export stays faithful data: to a file it is the stored text byte for
byte (and import reads it back), to a terminal CSV shows controls as `\\xNN`, and JSON Lines
always writes C1 controls as JSON escapes.

Every command runs in this process (typer's CliRunner on the real app).
"""

from __future__ import annotations

import csv
import io
import json
import re

import pytest
from sqlalchemy import text
from typer.testing import CliRunner

from evo0_eval.cli.main import app
from evo0_eval.errors import UserError
from tests.conftest import db_connect, write

RAW = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]")
EVIL = "\\e]0;pwned\\a\\e[31m\\x9b2J\\u202e"  # YAML escapes: OSC title, CSI, 8-bit CSI, RLO
EVIL_TEXT = "\x1b]0;pwned\x07\x1b[31m\x9b2J\u202e"

PROTOCOL = f"""\
name: esc
version: "1{EVIL}"
seed: 3
blinding: false
policies: {{baseline: a, compare: [b]}}
failure_tags: [slip]
tasks:
  - id: t
    title: "T [red]R[/red]{EVIL}"
    instruction: "do it [link=http://e]x[/link]{EVIL}"
    trials: 2
    initial_conditions: ["[bold]one[/bold]", "two{EVIL}"]
    setup: "on {{initial}}"
"""


def run_cli(*args: str, input: str | None = None):
    """(exit code, stdout, stderr) as `main()` would give them, in process."""
    res = CliRunner().invoke(app, list(args), input=input)
    err = res.stderr
    code = res.exit_code
    if isinstance(res.exception, UserError):
        from evo0_eval.textsafe import visible

        err, code = err + f"evo0-eval: error: {visible(res.exception)}\n", 1
    elif res.exception is not None and not isinstance(res.exception, SystemExit):
        raise res.exception
    return code, res.stdout, err


def assert_clean(*outputs: str) -> None:
    for out in outputs:
        found = RAW.findall(out.replace("\n", "").replace("\t", ""))
        assert not found, (found, out[-2000:])


@pytest.fixture
def proto(tmp_path):
    return write(tmp_path / "esc.yaml", PROTOCOL)


def _imported(tmp_path, proto, notes: str = "", operator: str = "ann") -> str:
    db = str(tmp_path / "t.db")
    rows = [
        ("t", p, i, "y" if p == "a" else "n", notes, operator)
        for i in ("[bold]one[/bold]", "two" + EVIL_TEXT)
        for p in ("a", "b")
    ]
    data = tmp_path / "in.csv"
    with open(data, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["task", "policy", "initial", "success", "notes", "operator"])
        w.writerows(rows)
    code, out, err = run_cli("import", str(data), "--protocol", str(proto), "--db", db)
    assert code == 0, err
    assert_clean(out, err)
    assert "v1\\x1b]0;pwned\\x07" in out, out
    return db


def test_run_start_line_and_session_show_escapes(tmp_path, proto):
    db = str(tmp_path / "t.db")
    _, out, err = run_cli("run", str(proto), "--db", db, "--operator", "ann", input="quit\n")
    assert "Campaign 1 created: esc v1\\x1b]0;pwned\\x07\\x1b[31m\\x9b2J\\u202e" in out, out
    assert_clean(out, err)


def test_serve_start_line_shows_escapes(tmp_path, proto, monkeypatch):
    import evo0_eval.web.serve as web_serve

    monkeypatch.setattr(web_serve, "serve", lambda *a, **k: None)  # no server: the line only
    code, out, err = run_cli("serve", str(proto), "--db", str(tmp_path / "t.db"))
    assert code == 0, err
    assert "created: esc v1\\x1b]0;pwned" in out, out
    assert_clean(out, err)


def test_amend_and_unblind_lines_show_escapes(tmp_path, proto):
    db = _imported(tmp_path, proto)
    code, out, err = run_cli(
        "amend",
        "1",
        "--db",
        db,
        "--notes",
        "n" + EVIL_TEXT,
        "--reason",
        "why" + EVIL_TEXT + "\nforged line",
    )
    assert code == 0, err
    assert_clean(out, err)
    assert len(out.strip().splitlines()) == 2, out  # the reason's newline forges no line


def test_error_lines_show_escapes(tmp_path, monkeypatch, capsys):
    """`main()` itself (not the runner): a UserError quoting raw text is printed escaped."""
    from evo0_eval.cli.main import main

    where = str(tmp_path / f"no{EVIL_TEXT}" / "t.db")
    monkeypatch.setattr("sys.argv", ["evo0-eval", "status", "--db", where])
    with pytest.raises(SystemExit) as exit_:
        main()
    out, err = capsys.readouterr()
    assert exit_.value.code == 1 and "does not exist" in err, err
    assert_clean(out, err)
    bad = write(tmp_path / "bad.yaml", PROTOCOL.replace("trials: 2", f'trials: "2{EVIL}"'))
    code, out2, err2 = run_cli("validate", str(bad))
    assert code == 1 and "trials" in err2, err2
    assert_clean(out2, err2)


def test_plan_never_parses_protocol_markup(tmp_path, proto):
    code, out, err = run_cli("plan", str(proto))
    assert code == 0, err
    assert "[bold]one[/bold]" in out, out
    assert_clean(out, err)


def test_export_csv_to_a_terminal_shows_controls(tmp_path, proto, monkeypatch):
    from evo0_eval.transfer import exporter

    db = _imported(tmp_path, proto, notes="note" + EVIL_TEXT + "\nline two")
    monkeypatch.setattr(exporter, "is_terminal", lambda out: True)
    code, out, err = run_cli("export", "--db", db)
    assert code == 0, err
    assert_clean(out, err)
    assert "note\\x1b]0;pwned\\x07" in out and "two\\x1b]0;pwned" in out, out


def test_export_to_a_file_is_faithful_and_imports_back(tmp_path, proto):
    notes = "note" + EVIL_TEXT + "\nline two\ttab"
    db = _imported(tmp_path, proto, notes=notes)
    out_csv, out_jsonl = tmp_path / "x.csv", tmp_path / "x.jsonl"
    assert run_cli("export", "--db", db, "--out", str(out_csv))[0] == 0
    assert run_cli("export", "--db", db, "--format", "jsonl", "--out", str(out_jsonl))[0] == 0
    with open(out_csv, newline="") as f:
        assert {r["notes"] for r in csv.DictReader(f)} == {notes}
    raw = out_jsonl.read_text()
    assert_clean(raw)  # JSON escapes only: \u001b, \u009b, \u202e
    assert {json.loads(line)["notes"] for line in raw.splitlines()} == {notes}
    for data in (out_csv, out_jsonl):
        again = str(tmp_path / f"again-{data.suffix[1:]}.db")
        code, _, err = run_cli("import", str(data), "--protocol", str(proto), "--db", again)
        assert code == 0, err
        with db_connect(again) as conn:
            assert set(conn.execute(text("SELECT notes FROM outcomes")).scalars()) == {notes}


def test_export_jsonl_to_stdout_has_no_raw_c1(tmp_path, proto):
    db = _imported(tmp_path, proto, notes="n" + EVIL_TEXT)
    code, out, err = run_cli("export", "--db", db, "--format", "jsonl")
    assert code == 0, err
    assert_clean(out, err)
    assert {json.loads(line)["notes"] for line in io.StringIO(out)} == {"n" + EVIL_TEXT}


def test_sim_progress_shows_bindings_and_invalid_reasons_literally():
    """A progress bar's description is Rich markup, and an invalid reason may quote a policy
    server: shown escaped and literal, in the bar and in the plain per-trial lines."""
    from types import SimpleNamespace

    from rich.console import Console

    from evo0_eval.backends.sim.progress import progress_reporter

    summary = SimpleNamespace(
        campaign_id=1, bindings={"a": "scripted:x" + EVIL_TEXT}, test_doubles={}
    )
    result = SimpleNamespace(trial_id=3, invalid="said [red]x[/red]" + EVIL_TEXT, label="")
    for terminal in (True, False):
        buf = io.StringIO()
        console = Console(file=buf, force_terminal=terminal, width=200)
        with progress_reporter(console, 2, summary) as rep:
            rep.trial(result, {})
        out = buf.getvalue()
        assert "said [red]x[/red]\\x1b]0;pwned" in out, out
        assert "scripted:x\\x1b]0;pwned" in out, out
        assert "\x1b]0;pwned" not in out and "\x9b" not in out and "\u202e" not in out
