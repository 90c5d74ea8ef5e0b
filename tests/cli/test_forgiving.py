"""The forgiving operator CLI (issue 9 §4), each item end to end through stdin with the real
CLI (scripted-input contract: no TTY, one line per prompt)."""

import json

import pytest
from sqlalchemy import create_engine, text

from evo0_eval.backends.operator import HELP
from tests.conftest import REPO, cli, write

RINGS = """\
name: rings
version: 1
seed: 5
policies: {baseline: pi0, compare: [evo0]}
failure_tags: [no_grasp, dropped]
tasks:
  - {id: ring, title: Ring, instruction: center it, trials: 2, setup: "sticker {initial}",
     score: {kind: rings, max: 5}}
  - {id: pick, title: Pick, instruction: pick it, trials: 2, setup: "sticker {initial}"}
"""


def rows(db, sql):
    with create_engine(f"sqlite:///{db}").connect() as c:
        return c.execute(text(sql)).all()


def setup(tmp_path, extra: str = ""):
    proto = write(tmp_path / "rings.yaml", RINGS.replace("failure_tags", extra + "failure_tags"))
    plan = json.loads(cli("plan", str(proto), "--format", "json", "--reveal").stdout)
    return proto, str(tmp_path / "t.db"), plan


def score_lines(item, ring="3"):
    """A whole trial: rollout, score, (tags only after a failure), notes."""
    if item["task"] == "ring":
        return ["", ring] + ([] if ring == "5" else ["no_grasp"]) + ["n1"]
    return ["", "y", "n1"]


def run(proto, db, lines, *args):
    return cli("run", str(proto), "--db", db, *args, input="\n".join(lines) + "\n")


def first_id(db):
    return rows(db, "SELECT id FROM trials ORDER BY seq LIMIT 1")[0][0]


@pytest.mark.slow
def test_1_saved_echoes_the_stored_outcome_and_resume_says_the_last_one(tmp_path):
    proto, db, plan = setup(tmp_path)
    r = run(proto, db, score_lines(plan[0]) + ["quit"])
    assert r.returncode == 0, r.stderr
    tid = first_id(db)
    expected = (
        "ring 3/5, tags no_grasp, notes 'n1'"
        if plan[0]["task"] == "ring"
        else "success, tags none, notes 'n1'"
    )
    assert f"Saved. Trial {tid}: {expected}" in r.stdout
    again = run(proto, db, ["quit"])
    assert f"last saved: trial {tid}, {expected}" in again.stdout


@pytest.mark.slow
def test_2_undo_shows_what_it_undid_and_enter_keeps_each_previous_answer(tmp_path):
    proto, db, plan = setup(tmp_path)
    lines = (
        ["", "2", "dropped", "wobbly"]
        if plan[0]["task"] == "ring"
        else ["", "n", "dropped", "wobbly"]
    )
    r = run(proto, db, lines + ["undo", "", "", "", "", "quit"])
    assert r.returncode == 0, r.stderr
    tid = first_id(db)
    assert f"Undone: trial {tid}" in r.stdout and "(was: " in r.stdout and "Enter keeps" in r.stdout
    assert rows(
        db,
        f"SELECT version, score, success, tags, notes FROM outcomes WHERE trial_id = {tid} "
        "ORDER BY version",
    )[1][3:] == ('["dropped"]', "wobbly")
    versions = rows(
        db, f"SELECT score, success FROM outcomes WHERE trial_id = {tid} ORDER BY version"
    )
    assert versions[0] == versions[1]  # Enter kept the score too
    assert rows(db, f"SELECT status FROM trials WHERE id = {tid}") == [("done",)]


@pytest.mark.slow
def test_3_invalid_undo_quit_and_help_work_at_every_prompt(tmp_path):
    proto, db, plan = setup(tmp_path)
    a, b = plan[0], plan[1]
    score_prompt = "2" if a["task"] == "ring" else "n"
    lines = ["", "help", "invalid camera fell over"]  # help and invalid at the score prompt
    lines += ["", score_prompt, "undo"]  # undo at the tags prompt: nothing saved yet
    lines += score_lines(b)[:-1] + ["quit"]  # quit at the notes prompt
    r = run(proto, db, lines)
    assert r.returncode == 0, r.stderr
    assert HELP in r.stdout and "nothing to undo yet" in r.stderr
    assert rows(db, "SELECT count(*) FROM outcomes") == [(0,)]  # quit left trial 2 unsaved
    assert rows(db, "SELECT status, invalid_reason FROM trials WHERE seq = 0") == [
        ("invalid", "camera fell over")
    ]
    # A note that starts with a command word is written with a leading quote.
    r = run(proto, db, score_lines(b)[:-1] + ["'undo the knot first", "quit"])
    assert rows(db, "SELECT notes FROM outcomes") == [("undo the knot first",)]


@pytest.mark.slow
def test_4_quit_prints_a_one_line_summary_and_how_to_resume(tmp_path):
    proto, db, plan = setup(tmp_path)
    r = run(proto, db, score_lines(plan[0]) + ["invalid reset error", "quit"])
    line = [x for x in r.stdout.splitlines() if x.startswith("Stopped:")]
    assert line == [
        f"Stopped: 1 scored and 1 invalid this session, 7 pending. "
        f"Resume: evo0-eval run {proto} --db {db}"
    ]


@pytest.mark.slow
def test_5_a_replacement_runs_at_the_end_of_its_own_cell(tmp_path):
    proto, db, plan = setup(tmp_path)
    cell = (plan[0]["task"], plan[0]["condition"], plan[0]["level"])
    in_cell = sum(1 for p in plan if (p["task"], p["condition"], p["level"]) == cell)
    lines = ["invalid gripper fault"]
    for item in plan[1:in_cell]:
        lines += score_lines(item)
    lines += score_lines(plan[0]) + ["quit"]  # the replacement comes right after its cell
    r = run(proto, db, lines)
    assert "runs at the end of this cell" in r.stdout
    stored = rows(db, "SELECT seq, task, status, replaces_id FROM trials ORDER BY seq")
    assert [s[0] for s in stored] == list(range(len(plan) + 1))
    assert stored[in_cell][3] is not None and stored[in_cell][2] == "done"
    assert all(s[1] == cell[0] for s in stored[: in_cell + 1])
    assert all(s[1] != cell[0] for s in stored[in_cell + 1 :])


@pytest.mark.slow
def test_6_amend_notes_or_tags_without_a_score_prints_before_and_after(tmp_path):
    proto, db, plan = setup(tmp_path)
    run(proto, db, score_lines(plan[0]) + ["quit"])
    tid = first_id(db)
    r = cli("amend", str(tid), "--notes", "seen on video", "--reason", "typo", "--db", db)
    assert r.returncode == 0, r.stderr
    assert "notes 'n1'" in r.stdout and "-> " in r.stdout and "notes 'seen on video'" in r.stdout
    r = cli("amend", str(tid), "--tags", "dropped", "--reason", "video", "--db", db)
    assert r.returncode == 0 and "tags dropped, notes 'seen on video'" in r.stdout, r.stderr
    last = rows(
        db,
        f"SELECT score, success, tags, notes FROM outcomes WHERE trial_id = {tid} ORDER BY version",
    )
    assert last[-1][2:] == ('["dropped"]', "seen on video") and last[-1][:2] == last[0][:2]
    bad = cli("amend", str(tid), "--reason", "x", "--db", db)
    assert (
        bad.returncode == 1
        and "nothing to change" in bad.stderr
        and len(bad.stderr.splitlines()) == 1
    )
    listing = cli("status", "--trials", "--db", db, "--format", "json")
    ids = [t["trial"] for t in json.loads(listing.stdout)["trials"]]
    assert tid in ids and len(ids) == len(plan)
    assert str(tid) in cli("status", "--trials", "--db", db).stdout


@pytest.mark.slow
def test_7_failure_tags_only_after_a_failure_unless_always(tmp_path):
    proto, db, plan = setup(tmp_path)
    top = ["", "5", "clean"] if plan[0]["task"] == "ring" else ["", "y", "clean"]
    r = run(proto, db, top + ["quit"])
    assert "failure tags" not in r.stdout and rows(db, "SELECT tags, notes FROM outcomes") == [
        ("[]", "clean")
    ]
    proto2, db2, plan2 = setup(tmp_path / "always", "ask_tags: always\n")
    top = ["", "5" if plan2[0]["task"] == "ring" else "y", "dropped", "tagged"]
    r = run(proto2, db2, top + ["quit"])
    assert "failure tags" in r.stdout and rows(db2, "SELECT tags, notes FROM outcomes") == [
        ('["dropped"]', "tagged")
    ]


@pytest.mark.slow
def test_8_status_next_shows_the_coming_trials_blinded(tmp_path):
    proto, db, plan = setup(tmp_path)
    run(proto, db, score_lines(plan[0]) + ["quit"])
    data = json.loads(cli("status", "--next", "3", "--db", db, "--format", "json").stdout)
    assert [t["code"] for t in data["next"]] == [
        c
        for (c,) in rows(
            db, "SELECT code FROM trials WHERE status = 'pending' ORDER BY seq LIMIT 3"
        )
    ]
    assert all("policy" not in t for t in data["next"]) and data["blinded"] is True
    table = cli("status", "--next", "3", "--db", db).stdout
    assert data["next"][0]["code"] in table and "pi0" not in table and "evo0" not in table


@pytest.mark.slow
def test_9_one_trial_number_everywhere(tmp_path):
    proto, db, plan = setup(tmp_path)
    r = run(proto, db, score_lines(plan[0]) + ["quit"])
    tid = first_id(db)
    assert f"--- Trial {tid} · code" in r.stdout and f"Saved. Trial {tid}:" in r.stdout
    trials = json.loads(cli("status", "--trials", "--db", db, "--format", "json").stdout)["trials"]
    assert trials[0]["trial"] == tid
    exported = cli("export", "--db", db, "--format", "jsonl").stdout.splitlines()
    assert json.loads(exported[0])["trial"] == tid


@pytest.mark.slow
def test_10_export_to_stdout_version_and_completion(tmp_path):
    proto, db, plan = setup(tmp_path)
    run(proto, db, score_lines(plan[0]) + ["quit"])
    dash = cli("export", "--db", db, "--out", "-")
    assert dash.returncode == 0 and dash.stdout == cli("export", "--db", db).stdout
    assert not (tmp_path / "-").exists()
    v = cli("--version")
    assert v.returncode == 0 and v.stdout.startswith("evo0-eval ")
    assert "--install-completion" in cli("--help").stdout
    assert "--install-completion" in (REPO / "README.md").read_text()
