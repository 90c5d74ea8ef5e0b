"""The terminal and the console store the same kind of answer (issue 21, item 8): failure
tags only with a trial that was not a full success, "Stopped: N scored" counts current
outcomes, and the console times a rollout from its own start."""

from __future__ import annotations

import json

from tests.cli.test_forgiving import RINGS, rows, run, score_lines
from tests.conftest import cli, write
from tests.web.conftest import next_of_kind, valid_answer


def _outcomes(store) -> int:
    from sqlalchemy import func, select

    from evo0_eval.store.schema import models as m

    with store.session() as s:
        return s.scalar(select(func.count()).select_from(m.Outcome))


def test_tags_with_a_full_success_are_one_line_422_and_nothing_is_stored(client, console):
    _, store = console
    b = next_of_kind(client, "binary", valid_answer)
    before = _outcomes(store)
    r = client.post(
        f"/api/v1/trials/{b['trial']}/outcome", json={"score": True, "tags": ["dropped"]}
    )
    assert r.status_code == 422, r.text
    detail = r.json()["detail"]
    assert "\n" not in detail and "full success" in detail and "dropped" in detail
    assert _outcomes(store) == before
    r = client.post(
        f"/api/v1/trials/{b['trial']}/outcome", json={"score": False, "tags": ["dropped"]}
    )
    assert r.status_code == 200 and r.json()["tags"] == ["dropped"]


def test_a_top_ring_with_tags_is_refused_on_the_page_and_the_answers_are_kept(client, console):
    _, store = console
    ring = next_of_kind(client, "rings", valid_answer)
    page = client.get("/")
    csrf = page.text.split('name="csrf" value="')[1].split('"')[0]
    before = _outcomes(store)
    r = client.post(
        f"/trials/{ring['trial']}/outcome",
        data={"csrf": csrf, "score": "5", "tags": "no_grasp", "notes": "kept note"},
    )
    assert r.status_code == 422 and "full success" in r.text and "kept note" in r.text
    assert _outcomes(store) == before


def test_stopped_counts_a_trial_scored_undone_and_rescored_once(tmp_path):
    proto = write(tmp_path / "rings.yaml", RINGS)
    plan = json.loads(cli("plan", str(proto), "--format", "json", "--reveal").stdout)
    db = str(tmp_path / "t.db")
    first = score_lines(plan[0])
    r = run(proto, db, first + ["undo"] + first + ["quit"])
    assert r.returncode == 0, r.stderr
    assert rows(db, "SELECT count(*) FROM trials WHERE status = 'done'") == [(1,)]
    line = [x for x in r.stdout.splitlines() if x.startswith("Stopped:")]
    assert len(line) == 1 and line[0].startswith("Stopped: 1 scored and 0 invalid"), line


def _started_elsewhere(store, campaign_id: int, trial_id: int, seconds_ago: float) -> None:
    """Another face (the terminal) showed and started the trial `seconds_ago`."""
    from datetime import timedelta

    from sqlalchemy import select

    from evo0_eval.store.schema import models as m
    from evo0_eval.store.writes import rollouts

    with store.session() as s:
        rollouts.start_trial(s, s.get(m.Trial, trial_id), "terminal")
        ev = s.scalars(
            select(m.Event).where(m.Event.kind == "start").order_by(m.Event.id.desc())
        ).first()
        ev.at = ev.at - timedelta(seconds=seconds_ago)
        s.commit()


def test_the_console_times_from_its_own_start_not_another_faces(client, console):
    con, store = console
    nxt = client.get("/api/v1/next").json()
    _started_elsewhere(store, con.service.campaign_id, nxt["trial"], 71)
    page = client.get("/")
    assert 'id="clock"' not in page.text and 'id="start"' in page.text  # start it here
    r = client.post(f"/api/v1/trials/{nxt['trial']}/outcome", json={"score": valid_answer(nxt)})
    assert r.status_code == 200 and r.json()["duration_s"] is None  # not 71 s
    nxt = client.get("/api/v1/next").json()
    _started_elsewhere(store, con.service.campaign_id, nxt["trial"], 71)
    assert client.post(f"/api/v1/trials/{nxt['trial']}/start", json={}).status_code == 200
    assert 'id="clock"' in client.get("/").text
    r = client.post(f"/api/v1/trials/{nxt['trial']}/outcome", json={"score": valid_answer(nxt)})
    assert r.status_code == 200 and 0 <= r.json()["duration_s"] < 71


def test_undo_then_rescore_keeps_the_rollouts_duration(client):
    nxt = client.get("/api/v1/next").json()
    url = f"/api/v1/trials/{nxt['trial']}/outcome"
    assert client.post(url, json={"score": valid_answer(nxt), "duration_s": 35}).status_code == 200
    assert client.post("/api/v1/undo", json={}).json()["previous"]["duration_s"] == 35
    r = client.post(url, json={"score": valid_answer(nxt)})
    assert r.status_code == 200 and r.json()["duration_s"] == 35
