"""The robot's stop through the console: POST /api/v1/estop and the Stop robot button mark
the running trial invalid at once (the console holds the lease), record the stop the router
watches, and refuse the next start until POST /api/v1/estop/resume or Resume robot."""

from __future__ import annotations

from evo0_eval.store.reads import safety as safety_reads
from evo0_eval.store.schema import models as m
from tests.web.test_pages import csrf_of


def _start_next(client) -> int:
    nxt = client.get("/api/v1/next").json()
    r = client.post(f"/api/v1/trials/{nxt['trial']}/start", json={})
    assert r.status_code == 200, r.text
    return nxt["trial"]


def test_api_estop_invalidates_the_running_trial_and_the_next_start_needs_a_resume(client, console):
    con, store = console
    trial = _start_next(client)
    assert client.get("/api/v1/estop").json() == {"stopped": False}
    r = client.post("/api/v1/estop", json={"reason": "arm near the operator"})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["trial"] == trial and body["reason"] == "arm near the operator"
    with store.session() as s:
        row = s.get(m.Trial, trial)
        assert row.status == m.INVALID
        assert (
            row.invalid_reason == "the robot was stopped during this trial: arm near the operator"
        )
        stop = safety_reads.stop_in_force(s, con.service.campaign_id)
    assert stop.source == "api" and stop.trial_id == trial
    status = client.get("/api/v1/estop").json()
    assert status["stopped"] and status["reason"] == "arm near the operator"
    nxt = client.get("/api/v1/next").json()["trial"]
    refused = client.post(f"/api/v1/trials/{nxt}/start", json={})
    assert refused.status_code == 409 and "the robot is stopped" in refused.json()["detail"]
    assert client.post("/api/v1/estop", json={}).json()["already"]  # one stop in force
    assert client.post("/api/v1/estop/resume", json={}).json() == {
        "resumed": True,
        "stop": "arm near the operator",
    }
    assert client.post(f"/api/v1/trials/{nxt}/start", json={}).status_code == 200
    assert client.post("/api/v1/estop/resume", json={}).json()["resumed"] is False


def test_the_stop_robot_button_and_the_resume_robot_banner(client, console):
    _con, store = console
    page = client.get("/").text
    assert "Stop robot" in page and "Resume robot" not in page
    trial = _start_next(client)
    r = client.post("/estop", data={"csrf": csrf_of(page)}, follow_redirects=False)
    assert r.status_code == 303
    page = client.get("/").text
    assert "The robot is stopped" in page and "Stop robot pressed in the console" in page
    assert "Resume robot" in page
    with store.session() as s:
        assert s.get(m.Trial, trial).status == m.INVALID
    assert client.post("/estop", data={"csrf": "0" * 64}).status_code == 403  # CSRF as ever
    client.post("/estop/resume", data={"csrf": csrf_of(page)}, follow_redirects=False)
    assert "The robot is stopped" not in client.get("/").text
