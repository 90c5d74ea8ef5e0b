"""`evo0-eval run` driven through stdin exactly as the README's scripted-input contract says."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
from sqlalchemy import text

from tests.conftest import cli, db_connect, json_value, write

BINARY = """\
name: bin
version: 1
seed: 3
policies: {baseline: pi0, compare: [evo0]}
failure_tags: [no_grasp, dropped]
tasks:
  - {id: pick, title: Pick, instruction: pick it, trials: 4, setup: "sticker {initial}"}
"""


def db_rows(db, sql):
    with db_connect(db) as c:
        return c.execute(text(sql)).all()


@pytest.mark.slow
def test_full_small_protocol_through_stdin(tmp_path, small_protocol, db_url):
    small_protocol.write_text(
        small_protocol.read_text().replace("failure_tags:", "ask_tags: always\nfailure_tags:")
    )  # tags asked after successes too
    db = db_url
    plan = json.loads(cli("plan", str(small_protocol), "--format", "json", "--reveal").stdout)
    lines = []
    for i, item in enumerate(plan):
        lines.append("")  # rollout finished
        if item["task"] == "ring":
            lines += ["6", "maybe", str(i % 6)]  # two rejected answers, then a ring
        elif item["condition"] == "distractor":
            lines += ["y", "n"] if i % 2 else ["n"]  # placed is not asked after a failed pick
        else:
            lines += ["", "y" if i % 3 else "n"]  # an empty answer is rejected
        lines += ["bogus, no_grasp", "no_grasp", f"note <b>{i}</b>"]
    r = cli(
        "run",
        str(small_protocol),
        "--db",
        str(db),
        "--operator",
        "ann",
        input="\n".join(lines) + "\n",
    )
    assert r.returncode == 0, r.stderr
    assert "complete" in r.stdout
    assert "ring score 6 is outside 0..5" in r.stderr and "unknown failure tag 'bogus'" in r.stderr
    assert "evo0" not in r.stdout and "pi0" not in r.stdout  # blinded
    rows = db_rows(
        db,
        "SELECT t.task, t.condition, t.policy, o.success, o.score, o.tags, o.notes, o.operator "
        "FROM trials t JOIN outcomes o ON o.id = t.outcome_id ORDER BY t.seq",
    )
    assert len(rows) == len(plan) == 12
    for i, (row, item) in enumerate(zip(rows, plan)):
        assert (row[0], row[1]) == (item["task"], item["condition"])  # arms: the secret's
        assert (
            json_value(row[5]) == ["no_grasp"] and row[6] == f"note <b>{i}</b>" and row[7] == "ann"
        )
        if item["task"] == "ring":
            assert row[4] == i % 6 and row[3] is None
        elif item["condition"] == "distractor":
            assert row[3] == 0
        else:
            assert row[3] == (1 if i % 3 else 0)
    stages = db_rows(db, "SELECT stage, passed FROM outcome_stages ORDER BY id")
    assert ("placed", 0) in stages and len(stages) == 2 * sum(
        1 for p in plan if p["condition"] == "distractor"
    )
    status = json.loads(cli("status", "--db", str(db), "--format", "json").stdout)
    assert (status["done"], status["pending"], status["invalid"]) == (12, 0, 0)


@pytest.mark.slow
def test_invalid_undo_quit_resume_and_amend(tmp_path, db_url):
    proto = write(tmp_path / "bin.yaml", BINARY)
    db = db_url
    script = [
        "",
        "y",
        "",  # trial 1 scored success (no tags asked)
        "invalid",
        "invalid camera unplugged",  # trial 2: reason required, then invalid
        "undo",  # trial 1 back to pending
        "",
        "n",
        "dropped",
        "re-scored",
        "quit",
    ]
    r = cli("run", str(proto), "--db", db, input="\n".join(script) + "\n")
    assert r.returncode == 0, r.stderr
    assert "say why" in r.stderr
    st = json.loads(cli("status", "--db", db, "--format", "json").stdout)
    assert (st["done"], st["pending"], st["invalid"]) == (1, 7, 1)
    first = db_rows(db, "SELECT id FROM trials WHERE seq = 0")[0][0]
    assert db_rows(
        db, f"SELECT version, success FROM outcomes WHERE trial_id={first} ORDER BY version"
    ) == [(1, 1), (2, 0)]
    repl = db_rows(db, "SELECT seq, replaces_id FROM trials WHERE replaces_id IS NOT NULL")
    assert repl[0][0] == 8
    r = cli("amend", str(first), "--score", "y", "--reason", "video shows success", "--db", db)
    assert r.returncode == 0, r.stderr
    assert db_rows(db, f"SELECT max(version) FROM outcomes WHERE trial_id={first}")[0][0] == 3
    bad = cli("amend", str(first), "--score", "maybe", "--reason", "x", "--db", db)
    assert bad.returncode == 1 and "--score" in bad.stderr
    events = [
        k for (k,) in db_rows(db, "SELECT kind FROM events WHERE kind != 'start' ORDER BY id")
    ]
    assert events == ["created", "score", "invalidate", "undo", "score", "amend"]
    r = cli("run", str(proto), "--db", db, input="\n".join(["", "y", ""] * 9) + "\n")
    assert "Resuming campaign 1" in r.stdout and "complete" in r.stdout


@pytest.mark.slow
def test_changed_protocol_is_refused_until_version_bump(tmp_path, db_url):
    proto = write(tmp_path / "bin.yaml", BINARY)
    db = db_url
    cli("run", str(proto), "--db", db, input="\n".join(["", "y", ""]) + "\nquit\n")
    proto.write_text(BINARY.replace("pick it", "pick the can"))
    r = cli("run", str(proto), "--db", db, input="quit\n")
    assert r.returncode == 1 and "bump 'version'" in r.stderr
    proto.write_text(BINARY.replace("pick it", "pick the can").replace("version: 1", "version: 2"))
    r = cli("run", str(proto), "--db", db, input="quit\n")
    assert r.returncode == 0 and "Campaign 2 created" in r.stdout


def _start(proto, db):
    return subprocess.Popen(
        [sys.executable, "-m", "evo0_eval", "run", str(proto), "--db", db],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        bufsize=1,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


def _wait_for(proc, needle, count=1, timeout=120):  # a deadline, not a timing: loaded CI
    seen, deadline = 0, time.time() + timeout
    while time.time() < deadline:
        line = proc.stdout.readline()
        if needle in line:
            seen += 1
            if seen == count:
                return
    raise AssertionError(f"never saw {needle!r}")


@pytest.mark.slow
def test_kill_9_loses_nothing_saved_and_duplicates_nothing(tmp_path, db_url):
    proto = write(tmp_path / "bin.yaml", BINARY)
    db = db_url
    p = _start(proto, db)
    _wait_for(p, "Policy code")
    for i in range(3):
        p.stdin.write(f"\n{'y' if i % 2 else 'n'}\n{'' if i % 2 else chr(10)}note {i}\n")
    _wait_for(p, "Saved.", count=3)
    busy = cli("run", str(proto), "--db", db, input="quit\n")
    assert busy.returncode == 1 and "being run by" in busy.stderr
    p.stdin.write("\ny\n")  # half of trial 4's answers
    p.stdin.flush()
    time.sleep(0.3)
    os.kill(p.pid, signal.SIGKILL)
    p.communicate()  # reaps it and closes its pipes
    saved = db_rows(
        db,
        "SELECT t.seq, o.notes FROM trials t JOIN outcomes o ON o.trial_id = t.id ORDER BY t.seq",
    )
    assert saved == [(0, "note 0"), (1, "note 1"), (2, "note 2")]
    r = cli("run", str(proto), "--db", db, input="\n".join(["", "y", "later"] * 5) + "\n")
    assert r.returncode == 0 and "Resuming" in r.stdout and "complete" in r.stdout, r.stderr
    rows = db_rows(
        db,
        "SELECT t.seq, count(o.id) FROM trials t JOIN outcomes o ON o.trial_id = t.id GROUP BY t.seq",
    )
    assert [n for _, n in rows] == [1] * 8


@pytest.mark.slow
def test_executor_runs_per_trial_with_substitution_and_stays_blind(tmp_path, db_url):
    proto = write(tmp_path / "bin.yaml", BINARY.replace("trials: 4", "trials: 1"))
    db = db_url
    script = tmp_path / "robot.py"
    script.write_text(
        "import sys, pathlib\nprint('running', sys.argv[1:])\n"
        "pathlib.Path(sys.argv[2]).write_text(sys.argv[1])\nsys.exit(3)\n"
    )
    template = f"{sys.executable} {script} {{policy}} {tmp_path}/art-{{trial}}-{{initial}}.txt"
    answers = ["", "", "y", ""] * 2  # start, score it, success, notes
    r = cli(
        "run",
        str(proto),
        "--db",
        db,
        "--executor",
        template,
        "--executor-artifact",
        f"{tmp_path}/art-{{trial}}-{{initial}}.txt",
        input="\n".join(answers) + "\n",
    )
    assert r.returncode == 0, r.stderr
    assert "exit code 3" in r.stdout and "running" not in r.stdout
    assert "pi0" not in r.stdout and "evo0" not in r.stdout
    rows = db_rows(
        db,
        "SELECT t.id, t.policy, t.artifact, o.extra FROM trials t JOIN outcomes o ON o.id = t.outcome_id",
    )
    assert len(rows) == 2
    for tid, policy, artifact, extra in rows:
        assert artifact == f"{tmp_path}/art-{tid}-1.txt"
        with open(artifact) as fh:
            assert fh.read() == policy
        info = json_value(extra)["executor"]
        assert info["exit_code"] == 3 and policy in info["output_tail"]
    bad = cli("run", str(proto), "--db", db, "--new", "--executor", "x {robot}", input="quit\n")
    assert bad.returncode == 1 and "unknown placeholder {robot}" in bad.stderr


@pytest.mark.slow
def test_sigint_at_a_prompt_prints_the_message_exits_130_and_stores_nothing_partial(
    tmp_path, db_url
):
    proto = write(tmp_path / "bin.yaml", BINARY)
    db = db_url
    p = _start(proto, db)
    _wait_for(p, "Policy code")
    p.stdin.write("\nn\n\nfirst\n\ny\n")  # trial 1 whole, half of trial 2
    p.stdin.flush()
    _wait_for(p, "Saved.")
    _wait_for(p, "Policy code")
    time.sleep(0.3)
    p.send_signal(signal.SIGINT)
    out, err = p.communicate(timeout=30)
    assert p.returncode == 130, err
    assert "Interrupted; every saved trial is stored. Run again to resume." in out
    assert "Traceback" not in err
    assert db_rows(db, "SELECT count(*) FROM outcomes") == [(1,)]
    assert db_rows(db, "SELECT count(*) FROM locks") == [(0,)]


@pytest.mark.slow
def test_run_on_a_finished_campaign_says_so_and_new_starts_another(tmp_path, db_url):
    proto = write(tmp_path / "bin.yaml", BINARY.replace("trials: 4", "trials: 1"))
    db = db_url
    r = cli("run", str(proto), "--db", db, input="\ny\n\n" * 2)
    assert r.returncode == 0 and "complete" in r.stdout, r.stderr
    again = cli("run", str(proto), "--db", db, input="quit\n")
    assert again.returncode == 1 and "campaign 1" in again.stderr and "is finished" in again.stderr
    assert "--new" in again.stderr and len(again.stderr.splitlines()) == 1
    fresh = cli("run", str(proto), "--db", db, "--new", input="quit\n")
    assert fresh.returncode == 0 and "Campaign 2 created" in fresh.stdout


@pytest.mark.slow
def test_invalid_utf8_and_a_huge_answer_at_the_prompt_do_not_crash(tmp_path, db_url):
    proto = write(tmp_path / "bin.yaml", BINARY.replace("trials: 4", "trials: 1"))
    db = db_url
    script = b"\xff\n" + b"z" * 3_000_000 + b"\n" + b"\ny\n\n" * 2
    r = subprocess.run(
        [sys.executable, "-m", "evo0_eval", "run", str(proto), "--db", db],
        input=script,
        capture_output=True,
        timeout=60,
    )
    assert r.returncode == 0 and b"Traceback" not in r.stderr, r.stderr[-2000:]
    assert b"not valid UTF-8" in r.stderr and b"answer too long" in r.stderr
    assert len(r.stderr) < 2000
    assert db_rows(db, "SELECT count(*) FROM outcomes") == [(2,)]
