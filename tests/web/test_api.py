"""REST API v1: every route, one-line 422s that store nothing, idempotent submissions."""

from __future__ import annotations

import json

import pytest
from sqlalchemy import func, select

from evo0_eval.store.schema import models as m
from tests.conftest import cli
from tests.web.conftest import POLICIES, next_of_kind, valid_answer


def n_outcomes(store) -> int:
    with store.session() as s:
        return s.scalar(select(func.count()).select_from(m.Outcome))


def status_of(store, trial_id: int) -> str:
    with store.session() as s:
        return s.get(m.Trial, trial_id).status


def test_next_shows_the_trial_and_never_the_policy(client):
    r = client.get("/api/v1/next")
    assert r.status_code == 200
    body = r.json()
    assert set(body) >= {
        "trial",
        "code",
        "task",
        "condition",
        "level",
        "initial",
        "instruction",
        "setup",
        "score",
        "failure_tags",
    }
    assert "policy" not in body and body["failure_tags"] == ["no_grasp", "dropped"]
    assert body["initial"] in body["setup"]
    assert not any(p in r.text for p in POLICIES)


def test_status_is_the_cli_status_json(client, console, tmp_path):
    api = client.get("/api/v1/status").json()
    out = cli("status", "--db", str(tmp_path / "t.db"), "--format", "json")
    assert out.returncode == 0, out.stderr
    assert api == json.loads(out.stdout)
    assert api["pending"] == 12 and len(api["cells"]) == 3


@pytest.mark.parametrize(
    "kind,score,tags,needle",
    [
        ("rings", 7, [], "outside 0..5"),
        ("rings", True, [], "integer 0..5"),
        ("rings", "maybe", [], "integer 0..5"),
        ("rings", 3, ["no_grsp"], "unknown failure tag 'no_grsp'"),
        ("binary", "maybe", [], "answer y or n, not 'maybe'"),
        ("binary", 1, [], "true or false"),
        ("stages", [False, True], [], "cannot succeed"),
        ("stages", [True], [], "expected 2 stage results"),
        ("rings", 2.5, [], "score"),
    ],
)
def test_a_bad_score_is_one_line_422_and_stores_nothing(client, console, kind, score, tags, needle):
    _, store = console
    nxt = next_of_kind(client, kind, valid_answer)
    before = n_outcomes(store)
    r = client.post(f"/api/v1/trials/{nxt['trial']}/outcome", json={"score": score, "tags": tags})
    assert r.status_code == 422
    detail = r.json()["detail"]
    assert isinstance(detail, str) and "\n" not in detail and needle in detail
    assert n_outcomes(store) == before and status_of(store, nxt["trial"]) == "pending"


def test_outcome_is_stored_and_echoed_and_the_same_key_stores_one(client, console):
    _, store = console
    nxt = next_of_kind(client, "rings", valid_answer)
    body = {"score": 4, "tags": ["dropped"], "notes": "slid", "duration_s": 12.5, "key": "k-1"}
    first = client.post(f"/api/v1/trials/{nxt['trial']}/outcome", json=body)
    assert first.status_code == 200
    stored = first.json()
    assert stored["score"] == 4 and stored["tags"] == ["dropped"] and stored["key"] == "k-1"
    assert stored["duration_s"] == 12.5 and stored["summary"] == "4/5"
    count = n_outcomes(store)
    again = client.post(f"/api/v1/trials/{nxt['trial']}/outcome", json=body)
    assert again.status_code == 200 and again.json() == stored
    assert n_outcomes(store) == count
    other = client.post(f"/api/v1/trials/{nxt['trial']}/outcome", json={**body, "key": "k-2"})
    assert other.status_code == 409 and "not pending" in other.json()["detail"]
    assert n_outcomes(store) == count


def test_a_saved_outcome_carries_the_next_trial_until_none_is_left(client):
    nxt = client.get("/api/v1/next").json()
    while nxt is not None:
        r = client.post(f"/api/v1/trials/{nxt['trial']}/outcome", json={"score": valid_answer(nxt)})
        assert r.status_code == 200
        now = client.get("/api/v1/next")
        assert r.json()["next"] == (now.json() if now.status_code == 200 else None)
        nxt = r.json()["next"]
    assert client.get("/api/v1/next").status_code == 204


def test_stages_and_binary_scores(client):
    st = next_of_kind(client, "stages", valid_answer)
    r = client.post(f"/api/v1/trials/{st['trial']}/outcome", json={"score": [True, False]})
    assert r.status_code == 200 and r.json()["score"] == [True, False]
    assert r.json()["summary"] == "picked_correct=y, placed=n"
    b = next_of_kind(client, "binary", valid_answer)
    r = client.post(f"/api/v1/trials/{b['trial']}/outcome", json={"score": False})
    assert r.status_code == 200 and r.json()["score"] is False


def test_start_then_outcome_stores_the_duration_since_start(client):
    nxt = client.get("/api/v1/next").json()
    assert client.post(f"/api/v1/trials/{nxt['trial']}/start", json={}).status_code == 200
    r = client.post(f"/api/v1/trials/{nxt['trial']}/outcome", json={"score": valid_answer(nxt)})
    assert r.status_code == 200 and r.json()["duration_s"] >= 0


def test_invalid_appends_a_replacement_and_refuses_bad_requests(client, console):
    _, _store = console
    nxt = client.get("/api/v1/next").json()
    assert (
        client.post(f"/api/v1/trials/{nxt['trial']}/invalid", json={"reason": ""}).status_code
        == 422
    )
    r = client.post(f"/api/v1/trials/{nxt['trial']}/invalid", json={"reason": "gripper fault"})
    assert r.status_code == 200
    assert r.json()["status"] == "invalid" and r.json()["replacement"] > nxt["trial"]
    again = client.post(f"/api/v1/trials/{nxt['trial']}/invalid", json={"reason": "again"})
    assert again.status_code == 409
    assert client.post("/api/v1/trials/99999/outcome", json={"score": 1}).status_code == 404
    assert client.get("/api/v1/status").json()["invalid"] == 1


def test_undo_returns_the_previous_answers(client):
    assert client.post("/api/v1/undo", json={}).status_code == 409
    nxt = client.get("/api/v1/next").json()
    client.post(
        f"/api/v1/trials/{nxt['trial']}/outcome",
        json={"score": valid_answer(nxt), "notes": "first try"},
    )
    r = client.post("/api/v1/undo", json={})
    assert r.status_code == 200
    assert r.json()["trial"] == nxt["trial"] and r.json()["status"] == "pending"
    assert r.json()["previous"]["notes"] == "first try"
    assert client.get("/api/v1/next").json()["trial"] == nxt["trial"]


def test_api_posts_must_be_json(client, console):
    _, store = console
    nxt = client.get("/api/v1/next").json()
    r = client.post(
        f"/api/v1/trials/{nxt['trial']}/outcome",
        content='{"score": 3}',
        headers={"content-type": "text/plain"},
    )
    assert r.status_code in (415, 422) and n_outcomes(store) == 0
    assert (
        client.post("/api/v1/undo", content="", headers={"content-type": "text/plain"}).status_code
        == 415
    )


def test_204_when_nothing_is_pending_and_the_campaign_finishes(client):
    for _ in range(12):
        nxt = client.get("/api/v1/next").json()
        assert (
            client.post(
                f"/api/v1/trials/{nxt['trial']}/outcome", json={"score": valid_answer(nxt)}
            ).status_code
            == 200
        )
    assert client.get("/api/v1/next").status_code == 204
    assert client.get("/api/v1/status").json()["finished"] is True
    assert "is complete" in client.get("/").text


def test_openapi_documents_every_route(client):
    schema = client.get("/api/v1/openapi.json").json()
    assert set(schema["paths"]) == {
        "/api/v1/status",
        "/api/v1/next",
        "/api/v1/undo",
        "/api/v1/trials/{trial}/start",
        "/api/v1/trials/{trial}/outcome",
        "/api/v1/trials/{trial}/invalid",
        "/api/v1/estop",
        "/api/v1/estop/resume",
        "/api/v1/review/next",
        "/api/v1/review/{code}",
    }


def test_a_trial_whose_policy_server_failed_is_invalidated_not_scored(client, console):
    from evo0_eval.store.writes import rollouts

    _, store = console
    nxt = client.get("/api/v1/next").json()
    client.post(f"/api/v1/trials/{nxt['trial']}/start", json={})
    with store.session() as s:
        rollouts.record_route(s, 1, nxt["trial"], {"calls": 3, "fault": "connection refused"})
    assert "connection refused" in client.get("/").text
    r = client.post(f"/api/v1/trials/{nxt['trial']}/outcome", json={"score": valid_answer(nxt)})
    assert r.status_code == 409 and "marked invalid" in r.json()["detail"]
    assert status_of(store, nxt["trial"]) == "invalid" and n_outcomes(store) == 0
