"""`evo0-eval review` (issue 24 section 2): a second rater's blind re-score at the terminal,
driven by scripted input like `run`; its rows, its stored order, what it never shows, and
the one-line refusals."""

from __future__ import annotations

import re

import pytest
from sqlalchemy import text

from tests.conftest import cli, db_connect, write

PROTO = """\
name: rev
version: 1
seed: 5
policies: {baseline: orca, compare: [heron]}
failure_tags: [no_grasp]
tasks:
  - {id: pick, title: Pick the can, instruction: pick it, trials: 3, setup: "sticker {initial}"}
"""
POLICIES = ("orca", "heron")
FAIL = "\nn\n\nOPNOTE orca slipped\n"  # rollout, failure, no tags, a note naming a policy
HEADER = re.compile(r"--- Review (R-[A-Z]{4}) · (\d+)/(\d+) ---")


def rows(db, sql):
    with db_connect(db) as c:
        return c.execute(text(sql)).all()


@pytest.fixture
def scored(tmp_path):
    """A blinded campaign with 5 of its 6 trials scored as failures by ann (still hidden),
    one trial's stored video path naming its policy."""
    proto = write(tmp_path / "rev.yaml", PROTO)
    db = str(tmp_path / "t.db")
    r = cli("run", str(proto), "--db", db, "--operator", "ann", input=FAIL * 5 + "quit\n")
    assert r.returncode == 0, r.stderr
    with db_connect(db) as c:
        c.execute(
            text("UPDATE trials SET artifact = 'videos/' || policy || '_t.mp4' WHERE seq = 1")
        )
        c.commit()
    return db


def review(db, rater="bea", answers="y\n\n" * 10, *extra):
    return cli("review", "--campaign", "1", "--rater", rater, "--db", db, *extra, input=answers)


def test_reviews_are_rows_of_their_own_and_no_outcome_changes(scored):
    before = rows(scored, "SELECT id, outcome_id, success, score, operator FROM trials ORDER BY id")
    n_outcomes = rows(scored, "SELECT count(*) FROM outcomes")[0][0]
    r = review(scored)
    assert r.returncode == 0, r.stderr
    assert "Review complete" in r.stdout
    got = rows(
        scored, "SELECT trial_id, outcome_id, rater, code, success, face, recorded_at FROM reviews"
    )
    done = rows(scored, "SELECT id, outcome_id FROM trials WHERE status = 'done'")
    assert sorted((g[0], g[1]) for g in got) == sorted(done) and len(got) == 5
    assert {g[2] for g in got} == {"bea"} and {g[5] for g in got} == {"terminal"}
    assert all(g[4] for g in got) and all(g[6] is not None for g in got)
    assert (
        rows(scored, "SELECT id, outcome_id, success, score, operator FROM trials ORDER BY id")
        == before
    )
    assert rows(scored, "SELECT count(*) FROM outcomes")[0][0] == n_outcomes


def test_a_resumed_review_goes_on_in_the_same_order_under_the_same_codes(scored):
    first = review(scored, answers="y\n\ny\n\nquit\n")
    assert first.returncode == 0, first.stderr
    shown = HEADER.findall(first.stdout)
    assert [p for _, p, _ in shown] == ["1", "2", "3"]
    second = review(scored)
    again = HEADER.findall(second.stdout)
    assert again[0] == shown[2]  # the quit trial comes back first, under its code
    codes = [c for c, _, _ in shown[:2] + again]
    assert len(codes) == len(set(codes)) == 5
    stored = rows(scored, "SELECT code FROM reviews ORDER BY id")
    assert [c for (c,) in stored] == codes
    display = {c for (c,) in rows(scored, "SELECT code FROM trials")}
    assert not display & set(codes)  # fresh codes, not the run's


def test_the_order_is_a_seeded_shuffle_stored_once(tmp_path, scored):
    from evo0_eval.service.review import ReviewService
    from evo0_eval.store.schema.db import open_store

    with open_store(scored) as store:
        svc = ReviewService(store, 1, "cy", seed=3)
        assert svc.open() == 5
        assert svc.open() == 5  # a second open adds no batch
    events = rows(scored, "SELECT payload FROM events WHERE kind = 'review_order'")
    assert len(events) == 1
    import json
    import random

    payload = json.loads(events[0][0])
    seq_order = [
        t for (t,) in rows(scored, "SELECT id FROM trials WHERE status='done' ORDER BY seq")
    ]
    expected = list(seq_order)
    random.Random(3).shuffle(expected)
    assert payload["trials"] == expected and payload["seed"] == 3 and payload["rater"] == "cy"


def test_no_policy_first_score_or_note_reaches_the_review_prompts(scored):
    r = review(scored)
    assert r.returncode == 0, r.stderr
    shown = r.stdout + r.stderr
    for name in POLICIES:
        assert name not in shown
    assert "failure" not in shown  # ann scored every trial a failure; bea typed y
    assert "OPNOTE" not in shown and "ann" not in shown
    display = [c for (c,) in rows(scored, "SELECT code FROM trials")]
    assert not any(re.search(rf"\b{c}\b", shown) for c in display)
    assert "Trial " not in shown  # no trial id (status --trials would map it to the score)
    assert "Video: videos/[blinded]_t.mp4" in shown  # the path, its policy masked


def test_trials_the_rater_scored_as_operator_are_not_offered(scored):
    r = review(scored, rater="ann")
    assert r.returncode == 1
    assert r.stderr.strip().startswith("evo0-eval: error: --campaign:")
    assert "Traceback" not in r.stderr
    assert rows(scored, "SELECT count(*) FROM events WHERE kind = 'review_order'")[0][0] == 0


@pytest.mark.parametrize(
    "args, where",
    [
        (["--campaign", "9", "--rater", "bea"], "--campaign: no campaign 9"),
        (["--campaign", "1", "--rater", "  "], "--rater: a rater name is required"),
        (["--campaign", "1"], "--rater: a rater name is required"),
        (["--rater", "bea"], "--campaign: name the campaign"),
        (["--campaign", "1", "--rater", "b\x1bea"], "--rater: a rater name must be"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(scored, args, where):
    r = cli("review", *args, "--db", scored, input="y\n\n")
    assert r.returncode == 1
    assert r.stderr.count("\n") == 1 and where in r.stderr and "Traceback" not in r.stderr
    assert rows(scored, "SELECT count(*) FROM reviews")[0][0] == 0
    assert rows(scored, "SELECT count(*) FROM events WHERE kind = 'review_order'")[0][0] == 0


def test_a_campaign_with_nothing_to_review_is_one_line(tmp_path):
    proto = write(tmp_path / "rev.yaml", PROTO)
    db = str(tmp_path / "t.db")
    assert cli("run", str(proto), "--db", db, input="quit\n").returncode == 0
    r = cli("review", "--campaign", "1", "--rater", "bea", "--db", db, input="y\n")
    assert r.returncode == 1 and r.stderr.count("\n") == 1
    assert "has no completed trials for bea to review" in r.stderr


def test_a_missing_database_is_one_line(tmp_path):
    r = cli("review", "--campaign", "1", "--rater", "bea", "--db", str(tmp_path / "no.db"))
    assert r.returncode == 1 and "no evo0-eval database here" in r.stderr
    assert not (tmp_path / "no.db").exists()


def test_bad_answers_are_asked_again_and_run_commands_are_refused(scored):
    r = review(scored, answers="maybe\nundo\ny\n\nquit\n")
    assert r.returncode == 0
    assert "undo is not a review command" in r.stderr
    assert rows(scored, "SELECT count(*) FROM reviews")[0][0] == 1
