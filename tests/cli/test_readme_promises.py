"""README promises checked end to end through the real CLI (subprocess, scripted stdin):
Ctrl-C and end of input store nothing partial, plain output without a TTY, blinding, the
blinded plan, contiguous cells, the executor block, `amend` for rings and stages, `run --seed`.

Policy ids are distinctive words (`alphapol`, `betapol`) so "never shown" cannot pass by a
coincidence of short names, nor fail because a display code happens to contain one."""

from __future__ import annotations

import json
import os
import select
import signal
import subprocess
import sys
import time

import pytest
from sqlalchemy import text

from tests.conftest import cli, cli_process, db_connect, json_value, write

IDS = ("alphapol", "betapol")
HEAD = """\
name: promises
version: 1
seed: 5
policies: {baseline: alphapol, compare: [betapol]}
failure_tags: [no_grasp]
"""
STAGED = (
    HEAD
    + """\
tasks:
  - {id: pick, title: Pick, instruction: pick it, trials: 2,
     score: {kind: stages, stages: [picked, placed]}}
"""
)
CELLS = (
    HEAD
    + """\
tasks:
  - {id: ring, title: Ring, instruction: center it, trials: 2, score: {kind: rings, max: 5}}
  - {id: pick, title: Pick, instruction: pick it, trials: 3}
conditions:
  - {id: base, title: Base}
  - id: height
    title: Height
    levels:
      - {id: up_5mm, title: 5 mm up, magnitude: 5, unit: mm}
      - {id: up_10mm, title: 10 mm up, magnitude: 10, unit: mm}
"""
)
BINARY = (
    HEAD
    + """\
tasks:
  - {id: pick, title: Pick, instruction: pick it, trials: 1}
"""
)


def rows(db, sql: str) -> list[tuple]:
    with db_connect(db) as c:
        return [tuple(r) for r in c.execute(text(sql)).all()]


def plan_json(proto, *extra: str) -> list[dict]:
    res = cli("plan", str(proto), "--format", "json", "--reveal", *extra)
    assert res.returncode == 0, res.stderr
    return json.loads(res.stdout)


def cell(item: dict) -> tuple:
    return item["task"], item["condition"], item["level"]


def assert_nothing_partial(db) -> None:
    """Trial 1 scored and stored; trial 2 (interrupted) pending, without any trace."""
    trials = rows(db, "SELECT seq, status, outcome_id FROM trials ORDER BY seq")
    assert trials[0][1] == "done" and trials[1][1:] == ("pending", None)
    assert rows(db, "SELECT count(*) FROM outcomes")[0][0] == 1
    assert rows(db, "SELECT count(*) FROM outcome_stages")[0][0] == 2  # trial 1's two stages
    assert [
        k for (k,) in rows(db, "SELECT kind FROM events WHERE kind != 'start' ORDER BY id")
    ] == ["created", "score"]
    assert rows(db, "SELECT count(*) FROM locks")[0][0] == 0


def read_until(proc: subprocess.Popen, needle: bytes, seen: bytearray, count: int = 1) -> None:
    """Read stdout (prompts end without a newline) until `needle` has appeared `count` times."""
    deadline = time.monotonic() + 60  # a hang guard, not a timing assertion
    while seen.count(needle) < count:
        left = deadline - time.monotonic()
        assert left > 0, f"never saw {needle!r}; got {bytes(seen[-400:])!r}"
        ready, _, _ = select.select([proc.stdout], [], [], left)
        chunk = os.read(proc.stdout.fileno(), 4096) if ready else b""
        assert chunk or not ready, f"output ended before {needle!r}: {bytes(seen[-400:])!r}"
        seen += chunk


def interrupt_at_second_stage(tmp_path, db_url) -> tuple[int, bytes, object, object]:
    """Score trial 1, answer trial 2's first stage, then Ctrl-C (SIGINT) at its second."""
    proto = write(tmp_path / "p.yaml", STAGED)
    db = db_url
    proc = subprocess.Popen(
        [sys.executable, "-m", "evo0_eval", "run", str(proto), "--db", str(db)],
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    seen = bytearray()
    try:
        proc.stdin.write(
            b"\ny\ny\n\n"
        )  # trial 1: rollout, both stages, notes (no tags after a success)
        proc.stdin.write(b"\ny\n")  # trial 2: rollout, first stage only
        proc.stdin.flush()
        read_until(proc, b"placed? [y/n] >", seen, count=2)  # at trial 2's second stage
        assert seen.count(b"Saved.") == 1
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        proc.kill()
    return proc.returncode, err + out, proto, db


@pytest.mark.slow
def test_ctrl_c_at_a_score_prompt_stores_nothing_partial(tmp_path, db_url):
    code, err, proto, db = interrupt_at_second_stage(tmp_path, db_url)
    assert code == 130 and b"Traceback" not in err, err
    assert_nothing_partial(db)
    again = cli("run", str(proto), "--db", str(db), input="quit\n")
    assert again.returncode == 0 and "Resuming campaign 1 (3 pending)" in again.stdout, again.stderr


@pytest.mark.slow
def test_ctrl_c_says_every_saved_trial_is_stored(tmp_path, db_url):
    """The README: after Ctrl-C, `Interrupted; every saved trial is stored. Run again to
    resume.` (and exit 130)."""
    code, err, _, _ = interrupt_at_second_stage(tmp_path, db_url)
    assert code == 130 and b"every saved trial is stored" in err, err


@pytest.mark.slow
def test_end_of_input_mid_trial_stores_nothing_partial(tmp_path, db_url):
    proto = write(tmp_path / "p.yaml", STAGED)
    db = db_url
    res = cli("run", str(proto), "--db", str(db), input="\ny\ny\n\n" + "\ny\n")
    assert res.returncode == 0, res.stderr
    assert res.stdout.count("Saved.") == 1 and "Input ended" in res.stdout
    assert_nothing_partial(db)


@pytest.mark.slow
def test_plain_output_without_a_tty_even_when_colour_is_forced(tmp_path, db_url):
    proto = write(tmp_path / "p.yaml", STAGED)
    db = db_url
    colour = {"FORCE_COLOR": "1", "CLICOLOR_FORCE": "1", "TERM": "xterm-256color"}
    # A real process with pipes for stdin/stdout: the no-TTY contract of the entry point.
    res = cli_process(
        "run", str(proto), "--db", db, input="\ny\nn\n\n\n" + "bogus\nquit\n", env=colour
    )
    assert res.returncode == 0 and "Saved." in res.stdout and "error: " in res.stderr
    assert "\x1b" not in res.stdout + res.stderr
    # The other commands print plain text when piped (no colour was asked for).
    for args in (("plan", str(proto)), ("status", "--db", db), ("campaigns", "--db", db)):
        out = cli(*args, env={"TERM": "xterm-256color"})
        assert out.returncode == 0 and "\x1b" not in out.stdout + out.stderr, (args, out.stdout)


@pytest.mark.slow
@pytest.mark.parametrize("blinding", [True, False])
def test_blinding_controls_what_the_operator_sees(tmp_path, blinding, db_url):
    flag = f"blinding: {str(blinding).lower()}\n"
    proto = write(tmp_path / "p.yaml", BINARY.replace("failure_tags", flag + "failure_tags"))
    db = db_url
    res = cli("run", str(proto), "--db", str(db), input="\ny\n\n" * 2)
    assert res.returncode == 0 and "complete" in res.stdout, res.stderr
    policies = [p for (p,) in rows(db, "SELECT policy FROM trials ORDER BY seq")]
    shown = [line for line in res.stdout.splitlines() if line.startswith("Policy")]
    if blinding:
        assert not any(pid in res.stdout + res.stderr for pid in IDS)
        codes = [c for (c,) in rows(db, "SELECT code FROM trials ORDER BY seq")]
        assert shown == [f"Policy code: {c}" for c in codes]
    else:
        assert shown == [f"Policy: {p}" for p in policies]
    table = cli("plan", str(proto))  # the plan table is blinded either way
    assert table.returncode == 0 and not any(pid in table.stdout for pid in IDS)


@pytest.mark.slow
def test_plan_table_is_blinded_and_json_reveal_shows_policies(tmp_path):
    proto = write(tmp_path / "p.yaml", CELLS)
    table = cli("plan", str(proto))
    assert table.returncode == 0, table.stderr
    assert not any(pid in table.stdout for pid in IDS) and "policy" not in table.stdout
    blind = json.loads(cli("plan", str(proto), "--format", "json").stdout)
    assert all("policy" not in item for item in blind)
    assert not any(pid in json.dumps(blind) for pid in IDS)
    revealed = plan_json(proto)
    assert {item["policy"] for item in revealed} == set(IDS)
    assert [item["code"] for item in revealed] == [item["code"] for item in blind]
    assert all(item["code"] in table.stdout for item in revealed)


@pytest.mark.slow
def test_cells_are_contiguous_and_a_replacement_ends_its_own_cell(tmp_path, db_url):
    proto = write(tmp_path / "p.yaml", CELLS)
    plan = plan_json(proto)
    order = [cell(item) for item in plan]
    runs = [c for i, c in enumerate(order) if i == 0 or order[i - 1] != c]
    assert len(runs) == len(set(order)) == 6  # 2 tasks x (base + 2 height levels)
    # An invalid trial in the middle of the first cell: the rest of that cell still runs
    # back to back, then its replacement (same cell, initial, policy), then the next cell.
    first = [i for i, c in enumerate(order) if c == order[0]]
    db = db_url

    def lines(item):
        return ["", "3", "", ""] if item["task"] == "ring" else ["", "y", ""]

    answers = []
    for i, item in enumerate(plan):
        answers += ["invalid gripper fault"] if i == first[1] else lines(item)
        if i == first[-1]:
            answers += lines(plan[first[1]])  # the replacement, right after its cell
    res = cli("run", str(proto), "--db", str(db), input="\n".join(answers) + "\n")
    assert res.returncode == 0 and "complete" in res.stdout, res.stderr
    shown = [
        line.split("code ")[1].strip(" -")
        for line in res.stdout.splitlines()
        if line.startswith("--- Trial")
    ]
    stored = rows(
        db,
        "SELECT code, task, condition, level, initial, policy, status, replaces_id "
        "FROM trials ORDER BY seq",
    )
    assert shown == [r[0] for r in stored]  # asked in the stored order
    end = first[-1] + 1
    expected = [(p["task"], p["condition"], p["level"], p["initial"]) for p in plan]
    assert [r[1:5] for r in stored[:end] + stored[end + 1 :]] == expected  # arms: the secret's
    bad, repl = stored[first[1]], stored[end]
    assert bad[6] == "invalid" and repl[6] == "done" and repl[1:6] == bad[1:6] and repl[7]


@pytest.mark.slow
def test_run_seed_follows_the_plan_of_that_seed(tmp_path, db_url):
    """The seed orders the cells and scenes; a blinded campaign's arms are its secret's."""
    proto = write(tmp_path / "p.yaml", CELLS)
    default, seeded = plan_json(proto), plan_json(proto, "--seed", "4242")
    assert [cell(p) + (p["initial"],) for p in default] != [
        cell(p) + (p["initial"],) for p in seeded
    ]
    db = db_url
    res = cli("run", str(proto), "--db", str(db), "--seed", "4242", input="quit\n")
    assert res.returncode == 0 and "seed 4242" in res.stdout, res.stderr
    stored = rows(
        db, "SELECT task, condition, level, initial, policy, code FROM trials ORDER BY seq"
    )
    assert [r[:4] for r in stored] == [
        (p["task"], p["condition"], p["level"], p["initial"]) for p in seeded
    ]
    assert f"code {stored[0][5]}" in res.stdout  # the first trial shown is the plan's first
    # ... but its codes are the campaign's own, drawn from its secret, not the plan's previews.
    assert [r[5] for r in stored] != [p["code"] for p in seeded]


@pytest.mark.slow
def test_amend_rings_and_stages(tmp_path, db_url):
    proto = write(
        tmp_path / "p.yaml",
        CELLS.replace(
            "trials: 3}", "trials: 1,\n     score: {kind: stages, stages: [picked, placed]}}"
        ).replace("trials: 2,", "trials: 1,"),
    )
    plan = plan_json(proto)
    answers = []
    for item in plan:
        answers += ["", "1"] if item["task"] == "ring" else ["", "n"]
        answers += ["", ""]
    db = db_url
    res = cli("run", str(proto), "--db", db, input="\n".join(answers) + "\n")
    assert res.returncode == 0 and "complete" in res.stdout, res.stderr
    ring = rows(db, "SELECT id FROM trials WHERE task = 'ring' ORDER BY seq")[0][0]
    staged = rows(db, "SELECT id FROM trials WHERE task = 'pick' ORDER BY seq")[0][0]
    ok = cli("amend", str(ring), "--score", "4", "--reason", "ring misread", "--db", db)
    assert ok.returncode == 0 and "outcome version 2" in ok.stdout, ok.stderr
    ok = cli("amend", str(staged), "--score", "y,n", "--reason", "video shows the pick", "--db", db)
    assert ok.returncode == 0 and "outcome version 2" in ok.stdout, ok.stderr
    assert rows(
        db,
        f"SELECT o.version, o.score, o.reason FROM trials t JOIN outcomes o "
        f"ON o.id = t.outcome_id WHERE t.id = {ring}",
    ) == [(2, 4, "ring misread")]
    assert rows(
        db, f"SELECT version, score FROM outcomes WHERE trial_id = {ring} ORDER BY version"
    ) == [(1, 1), (2, 4)]
    current = rows(
        db,
        f"SELECT s.stage, s.passed FROM trials t JOIN outcome_stages s "
        f"ON s.outcome_id = t.outcome_id WHERE t.id = {staged} ORDER BY s.position",
    )
    assert current == [("picked", 1), ("placed", 0)]
    amends = rows(db, "SELECT trial_id FROM events WHERE kind = 'amend' ORDER BY id")
    assert amends == [(ring,), (staged,)]
    for trial, score in ((ring, "6"), (ring, "y"), (staged, "y")):
        bad = cli("amend", str(trial), "--score", score, "--reason", "x", "--db", db)
        assert bad.returncode == 1 and "--score" in bad.stderr, (score, bad.stderr)
        assert len(bad.stderr.strip().splitlines()) == 1
    assert rows(db, "SELECT count(*) FROM outcomes")[0][0] == len(plan) + 2


ROBOT = """\
import json, pathlib, sys
out = pathlib.Path(sys.argv[1])
out.write_text(json.dumps(sys.argv[2:]))
print("ROBOT-OUTPUT policy", sys.argv[2])
print("ROBOT-ERR policy", sys.argv[2], file=sys.stderr)
sys.exit(4)
"""


def test_executor_substitutes_without_a_shell_and_keeps_output_off_screen(tmp_path, db_url):
    proto = write(tmp_path / "p.yaml", BINARY)
    robot = write(tmp_path / "robot.py", ROBOT)
    db = db_url
    template = (
        f"{sys.executable} {robot} {tmp_path}/args-{{trial}}.json {{policy}} {{task}} "
        f"{{initial}} {{trial}} '; touch {tmp_path}/X' '$(touch {tmp_path}/Y)' "
        f"'| touch {tmp_path}/Z' '*'"
    )
    res = cli(
        "run",
        str(proto),
        "--db",
        str(db),
        "--executor",
        template,
        cwd=tmp_path,
        input="\n\ny\n\n" * 2,
    )  # start, score it, success, notes
    assert res.returncode == 0 and "complete" in res.stdout, res.stderr
    assert res.stdout.count("exit code 4") == 2
    assert "ROBOT" not in res.stdout + res.stderr
    assert not any(pid in res.stdout + res.stderr for pid in IDS)
    assert not any((tmp_path / name).exists() for name in "XYZ")
    for tid, policy, extra in rows(
        db, "SELECT t.id, t.policy, o.extra FROM trials t JOIN outcomes o ON o.id = t.outcome_id"
    ):
        argv = json.loads((tmp_path / f"args-{tid}.json").read_text())
        assert argv == [
            policy,
            "pick",
            "1",
            str(tid),
            f"; touch {tmp_path}/X",
            f"$(touch {tmp_path}/Y)",
            f"| touch {tmp_path}/Z",
            "*",
        ]
        info = json_value(extra)["executor"]
        assert info["exit_code"] == 4 and f"ROBOT-OUTPUT policy {policy}" in info["output_tail"]
        assert f"ROBOT-ERR policy {policy}" in info["output_tail"]


HANG = """\
import os, pathlib, sys, time
pathlib.Path(sys.argv[1]).write_text(str(os.getpid()))
time.sleep(600)
"""


@pytest.mark.slow
def test_executor_timeout_kills_the_command_and_the_trial_can_be_invalid(tmp_path, db_url):
    hang = write(tmp_path / "hang.py", HANG)
    pidfile = tmp_path / "pid"
    proto = write(
        tmp_path / "p.yaml",
        BINARY
        + (
            f"executor:\n  command: [{json.dumps(sys.executable)}, {json.dumps(str(hang))}, "
            f"{json.dumps(str(pidfile))}]\n  timeout_s: 5\n"
        ),
    )
    db = db_url
    res = cli("run", str(proto), "--db", str(db), "--yes", input="\ninvalid robot hung\nquit\n")
    assert res.returncode == 0, res.stderr
    assert "timed out after 5 s" in res.stderr and "marked invalid" in res.stdout
    pid = int(pidfile.read_text())
    with pytest.raises(ProcessLookupError):
        os.kill(pid, 0)  # killed (and reaped), not left running behind the session
    trials = rows(db, "SELECT status, invalid_reason, replaces_id FROM trials ORDER BY seq")
    assert trials[0] == ("invalid", "robot hung", None) and trials[-1][2] is not None
    assert rows(db, "SELECT count(*) FROM outcomes")[0][0] == 0
