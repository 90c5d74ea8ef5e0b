"""The REST API acts on the trial to run now only (issue 26, item 3): scoring, starting or
invalidating any other trial is a one-line 409 that stores nothing; a submission key binds
to its body (another body: 422) and to the outcome it stored (a replay after undo: 409)."""

from __future__ import annotations

import pytest
from sqlalchemy import func, select

from evo0_eval.store.schema import models as m
from tests.conftest import write
from tests.web.conftest import PROTOCOL, valid_answer


def n_outcomes(store) -> int:
    with store.session() as s:
        return s.scalar(select(func.count()).select_from(m.Outcome))


def pending_ids(store) -> list[int]:
    with store.session() as s:
        return list(
            s.scalars(select(m.Trial.id).where(m.Trial.status == m.PENDING).order_by(m.Trial.seq))
        )


def answer_for(store, trial_id: int):
    """A valid score for the trial's cell in the console's protocol (tests/web/conftest.py)."""
    with store.session() as s:
        t = s.get(m.Trial, trial_id)
        return 3 if t.task == "ring" else [True, True] if t.condition == "distractor" else True


def one_line_409(r, needle: str) -> None:
    assert r.status_code == 409, r.text
    detail = r.json()["detail"]
    assert "\n" not in detail and needle in detail, detail


def test_scoring_another_trial_while_one_runs_is_refused(client, console):
    _, store = console
    first, later = pending_ids(store)[0], pending_ids(store)[5]
    assert client.post(f"/api/v1/trials/{first}/start", json={}).status_code == 200
    r = client.post(f"/api/v1/trials/{later}/outcome", json={"score": answer_for(store, later)})
    one_line_409(r, f"trial {later} is not the trial to run now (trial {first} ")
    assert "nothing was stored" in r.json()["detail"] and n_outcomes(store) == 0
    nxt = client.get("/api/v1/next").json()
    assert nxt["trial"] == first
    assert (
        client.post(
            f"/api/v1/trials/{first}/outcome", json={"score": valid_answer(nxt)}
        ).status_code
        == 200
    )


def test_scoring_ahead_of_the_order_is_refused_when_nothing_runs(client, console):
    _, store = console
    first, second = pending_ids(store)[:2]
    r = client.post(f"/api/v1/trials/{second}/outcome", json={"score": answer_for(store, second)})
    one_line_409(r, f"not the trial to run now (trial {first} ")
    assert n_outcomes(store) == 0


def test_starting_another_trial_is_refused(client, console):
    _, store = console
    first, second, third = pending_ids(store)[:3]
    one_line_409(
        client.post(f"/api/v1/trials/{third}/start", json={}),
        f"trial {third} is not the trial to run now",
    )
    assert client.post(f"/api/v1/trials/{first}/start", json={}).status_code == 200
    one_line_409(
        client.post(f"/api/v1/trials/{second}/start", json={}), f"(trial {first} "
    )  # the running one stays the one to score
    assert client.post(f"/api/v1/trials/{first}/start", json={}).status_code == 200  # again
    with store.session() as s:
        starts = s.scalars(select(m.Event.trial_id).where(m.Event.kind == "start")).all()
    assert set(starts) == {first}


def test_invalidating_another_trial_is_refused(client, console):
    _, store = console
    later = pending_ids(store)[3]
    r = client.post(f"/api/v1/trials/{later}/invalid", json={"reason": "gripper fault"})
    one_line_409(r, "nothing was marked invalid")
    assert later in pending_ids(store)


def test_the_same_key_with_another_body_is_422(client, console):
    _, store = console
    nxt = client.get("/api/v1/next").json()
    body = {"score": valid_answer(nxt), "notes": "slid", "key": "k-1"}
    first = client.post(f"/api/v1/trials/{nxt['trial']}/outcome", json=body)
    assert first.status_code == 200
    again = client.post(f"/api/v1/trials/{nxt['trial']}/outcome", json=body)
    assert again.status_code == 200 and again.json()["version"] == first.json()["version"]
    other = client.post(
        f"/api/v1/trials/{nxt['trial']}/outcome", json={**body, "notes": "it did not slide"}
    )
    assert other.status_code == 422, other.text
    assert "submission key 'k-1' was used for another answer" in other.json()["detail"]
    assert n_outcomes(store) == 1


def test_a_replay_after_undo_is_409_and_stores_nothing(client, console):
    _, store = console
    nxt = client.get("/api/v1/next").json()
    body = {"score": valid_answer(nxt), "key": "k-undo"}
    assert client.post(f"/api/v1/trials/{nxt['trial']}/outcome", json=body).status_code == 200
    assert client.post("/api/v1/undo", json={}).json()["trial"] == nxt["trial"]
    r = client.post(f"/api/v1/trials/{nxt['trial']}/outcome", json=body)
    one_line_409(
        r,
        f"submission key 'k-undo' stored version 1 of trial {nxt['trial']}, which was undone since",
    )
    assert nxt["trial"] in pending_ids(store) and n_outcomes(store) == 1
    fresh = client.post(f"/api/v1/trials/{nxt['trial']}/outcome", json={**body, "key": "k-new"})
    assert fresh.status_code == 200 and fresh.json()["version"] == 2


@pytest.fixture
def station(tmp_path, db_url):
    from fastapi.testclient import TestClient

    from evo0_eval.campaign import open_campaign
    from evo0_eval.protocol import load_protocol
    from evo0_eval.store.schema.db import open_store
    from evo0_eval.web.serve import open_console

    store = open_store(db_url)
    camp = open_campaign(store, load_protocol(write(tmp_path / "small.yaml", PROTOCOL)))
    con = open_console(store, camp.id, "north", station="north")
    with TestClient(con.app) as client:
        yield store, client
    con.lease.release()
    store.close()


def test_a_station_scores_its_cell_in_order(station):
    store, client = station
    nxt = client.get("/api/v1/next").json()
    with store.session() as s:
        cell = s.scalars(
            select(m.Trial.id)
            .where(
                m.Trial.task == nxt["task"],
                m.Trial.condition.is_not_distinct_from(nxt["condition"]),
                m.Trial.level.is_not_distinct_from(nxt["level"]),
                m.Trial.status == m.PENDING,
            )
            .order_by(m.Trial.seq)
        ).all()
    assert cell[0] == nxt["trial"] and len(cell) > 1
    one_line_409(
        client.post(f"/api/v1/trials/{cell[1]}/outcome", json={"score": valid_answer(nxt)}),
        f"not the trial to run now (trial {cell[0]} ",
    )
    assert n_outcomes(store) == 0
    assert (
        client.post(
            f"/api/v1/trials/{cell[0]}/outcome", json={"score": valid_answer(nxt)}
        ).status_code
        == 200
    )
