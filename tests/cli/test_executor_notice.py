"""Executors are announced (issue 26 §8): an `executor:` inherited from an included file is
printed in full with its origin by `validate` and the first `run`, and `run` asks once per
campaign (an audit event) unless `--yes`; scripted input without `--yes` is refused before
anything runs."""

import json
import sys

from sqlalchemy import create_engine, text

from evo0_eval.cli import executor_notice
from tests.conftest import cli, write

MAIN = """\
include: base.yaml
name: inc
version: 1
policies: {baseline: orca, compare: [heron]}
tasks:
  - {id: t, title: T, instruction: i, trials: 1}
"""


def setup(tmp_path):
    marker = tmp_path / "ran"
    cmd = [sys.executable, "-c", f"open({str(marker)!r}, 'a').write('x')"]
    write(tmp_path / ".evo0-protocols", "")
    write(tmp_path / "base.yaml", f"executor: {{command: {json.dumps(cmd)}}}\n")
    return write(tmp_path / "main.yaml", MAIN), str(tmp_path / "t.db"), marker


def events(db):
    with create_engine(f"sqlite:///{db}").connect() as c:
        return [
            (k, o, json.loads(p))
            for k, o, p in c.execute(
                text("SELECT kind, operator, payload FROM events WHERE kind = 'executor_ok'")
            )
        ]


ONE_TRIAL = "\n\ny\n\nquit\n"  # start (runs the executor), score it, y, notes, quit


def test_validate_prints_the_inherited_command_and_its_file(tmp_path):
    proto, _, _ = setup(tmp_path)
    r = cli("validate", str(proto))
    assert r.returncode == 0, r.stderr
    line = r.stdout.splitlines()[1]
    assert line.startswith(f"executor: {sys.executable} -c ")
    assert f"{tmp_path / 'base.yaml'}:1:" in line and f"included by {proto}" in line


def test_scripted_run_without_yes_is_refused_before_anything_runs(tmp_path):
    proto, db, marker = setup(tmp_path)
    r = cli("run", str(proto), "--db", db, input=ONE_TRIAL)
    assert r.returncode == 1 and not marker.exists()
    assert "not confirmed" in r.stderr and "--yes" in r.stderr and len(r.stderr.splitlines()) == 1
    assert sys.executable in r.stdout and "base.yaml:1:" in r.stdout
    assert "Campaign" not in r.stdout  # nothing was created


def test_yes_confirms_once_per_campaign_and_is_remembered(tmp_path):
    proto, db, marker = setup(tmp_path)
    r = cli("run", str(proto), "--db", db, "--yes", "--operator", "ann", input=ONE_TRIAL)
    assert r.returncode == 0 and marker.read_text() == "x", r.stderr
    ((_, who, payload),) = events(db)
    assert who == "ann" and payload["how"] == "--yes" and payload["command"][0] == sys.executable
    assert "base.yaml:1:" in payload["source"]
    again = cli("run", str(proto), "--db", db, input=ONE_TRIAL)  # scripted, no --yes: resumes
    assert again.returncode == 0 and "confirmed by ann" in again.stdout, again.stderr
    assert marker.read_text() == "xx" and len(events(db)) == 1
    new = cli("run", str(proto), "--db", db, "--new", input=ONE_TRIAL)  # another campaign
    assert new.returncode == 1 and "not confirmed" in new.stderr and marker.read_text() == "xx"


def test_a_person_at_a_terminal_is_asked(tmp_path, monkeypatch):
    proto, db, marker = setup(tmp_path)
    monkeypatch.setattr(executor_notice, "_terminal", lambda: True)
    no = cli("run", str(proto), "--db", db, input="n\n" + ONE_TRIAL)
    assert no.returncode == 1 and "executor not confirmed" in no.stderr and not marker.exists()
    yes = cli("run", str(proto), "--db", db, "--operator", "bo", input="y\n" + ONE_TRIAL)
    assert yes.returncode == 0 and marker.exists(), yes.stderr
    assert [(who, p["how"]) for _, who, p in events(db)] == [("bo", "prompt")]


def test_a_typed_executor_is_printed_not_asked(tmp_path):
    proto = write(tmp_path / "p.yaml", MAIN.replace("include: base.yaml\n", ""))
    marker = tmp_path / "typed"
    template = f"{sys.executable} -c \"open('{marker}', 'w')\""
    r = cli(
        "run", str(proto), "--db", str(tmp_path / "t.db"), "--executor", template, input=ONE_TRIAL
    )
    assert r.returncode == 0 and marker.exists(), r.stderr
    assert f"Executor (from --executor): {sys.executable} -c" in r.stdout
