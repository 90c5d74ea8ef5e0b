"""Pages through the TestClient: CSRF on every form, the token, CSP, score by form, undo
pre-fill, stage order, the lease shared with `run`."""

from __future__ import annotations

import re

import pytest
from sqlalchemy import func, select

from evo0_eval.errors import UserError
from evo0_eval.store.schema import models as m
from tests.conftest import cli
from tests.web.conftest import POLICIES, next_of_kind, valid_answer


def csrf_of(html: str) -> str:
    return re.search(r'name="csrf" value="([^"]+)"', html).group(1)


def key_of(html: str) -> str:
    return re.search(r'name="key" value="([^"]+)"', html).group(1)


def n_outcomes(store) -> int:
    with store.session() as s:
        return s.scalar(select(func.count()).select_from(m.Outcome))


def test_page_shows_the_trial_blinded_with_a_strict_csp(client):
    r = client.get("/")
    assert r.status_code == 200
    csp = r.headers["content-security-policy"]
    assert "default-src 'self'" in csp and "unsafe-inline" not in csp
    nxt = client.get("/api/v1/next").json()
    assert nxt["code"] in r.text and nxt["setup"] in r.text and "Progress: 0/12" in r.text
    assert not any(p in r.text for p in POLICIES)
    assert not re.search(r'(src|href)="(https?:)?//', r.text)  # nothing outside this server
    assert "<script>" not in r.text  # no inline script
    assert client.get("/static/htmx.min.js").status_code == 200


@pytest.mark.parametrize(
    "path", ["/trials/{t}/outcome", "/trials/{t}/invalid", "/undo", "/trials/{t}/start"]
)
def test_every_form_needs_the_session_csrf_token(client, console, path):
    _, store = console
    html = client.get("/").text
    t = client.get("/api/v1/next").json()["trial"]
    url = path.format(t=t)
    data = {"score": "3", "success": "y", "reason": "x", "key": "k"}
    assert client.post(url, data=data).status_code == 403
    assert client.post(url, data={**data, "csrf": "0" * 64}).status_code == 403
    from fastapi.testclient import TestClient

    con, _ = console
    with TestClient(con.app) as other:  # another browser: its own session, not this token
        other.get("/")
        assert other.post(url, data={**data, "csrf": csrf_of(html)}).status_code == 403
    assert n_outcomes(store) == 0
    assert client.get("/api/v1/status").json()["invalid"] == 0


def test_score_by_form_saved_echo_and_double_tap(client, console):
    _, store = console
    nxt = next_of_kind(client, "rings", valid_answer)
    html = client.get("/").text
    assert 'value="5"' in html and "bullseye" in html
    form = {
        "csrf": csrf_of(html),
        "key": key_of(html),
        "score": "4",
        "tags": ["dropped"],
        "notes": "edge",
    }
    count = n_outcomes(store)
    r1 = client.post(f"/trials/{nxt['trial']}/outcome", data=form, follow_redirects=False)
    r2 = client.post(f"/trials/{nxt['trial']}/outcome", data=form, follow_redirects=False)
    assert r1.status_code == r2.status_code == 303
    assert n_outcomes(store) == count + 1
    page = client.get(r1.headers["location"]).text
    assert (
        "Saved." in page and f"Trial {nxt['trial']}" in page and "4/5" in page and "dropped" in page
    )


def test_a_bad_form_answer_is_shown_and_nothing_stored(client, console):
    _, store = console
    nxt = next_of_kind(client, "rings", valid_answer)
    html = client.get("/").text
    before = n_outcomes(store)
    r = client.post(
        f"/trials/{nxt['trial']}/outcome",
        data={"csrf": csrf_of(html), "key": "k", "score": "9", "notes": "kept"},
    )
    assert r.status_code == 422 and "outside 0..5" in r.text and "kept" in r.text
    assert n_outcomes(store) == before
    assert client.get("/api/v1/next").json()["trial"] == nxt["trial"]


def test_stage_after_a_failed_one_is_recorded_n(client):
    nxt = next_of_kind(client, "stages", valid_answer)
    html = client.get("/").text
    r = client.post(
        f"/trials/{nxt['trial']}/outcome",
        follow_redirects=False,
        data={"csrf": csrf_of(html), "key": "s", "stage_picked_correct": "n", "stage_placed": "y"},
    )
    assert r.status_code == 303
    assert "picked_correct=n, placed=n" in client.get(r.headers["location"]).text


def test_undo_shows_what_it_undid_and_prefills(client):
    nxt = next_of_kind(client, "rings", valid_answer)
    html = client.get("/").text
    client.post(
        f"/trials/{nxt['trial']}/outcome",
        data={
            "csrf": csrf_of(html),
            "key": key_of(html),
            "score": "2",
            "tags": "no_grasp",
            "notes": "bumped",
        },
    )
    r = client.post("/undo", data={"csrf": csrf_of(html)})
    assert r.status_code == 200 and "Undone:" in r.text and nxt["code"] in r.text
    assert re.search(r'value="2" checked', r.text) and "bumped</textarea>" in r.text
    assert re.search(r'value="no_grasp" checked', r.text)


def test_invalid_by_form_and_the_dashboard(client):
    nxt = client.get("/api/v1/next").json()
    html = client.get("/").text
    r = client.post(
        f"/trials/{nxt['trial']}/invalid", data={"csrf": csrf_of(html), "reason": "reset error"}
    )
    assert r.status_code == 200 and "marked invalid (reset error)" in r.text
    dash = client.get("/dashboard").text
    assert 'hx-get="/dashboard/cells"' in dash and "1 invalid" in dash
    assert '<section id="cells"' in client.get("/dashboard/cells").text


def test_the_token_guards_every_request(console):
    from fastapi.testclient import TestClient

    from evo0_eval.web.app import create_app

    con, _ = console
    app = create_app(con.service, token="s3cret")
    with TestClient(app) as c:
        for path in (
            "/",
            "/dashboard",
            "/api/v1/next",
            "/api/v1/openapi.json",
            "/static/console.css",
        ):
            assert c.get(path).status_code == 401
        assert c.get("/?token=wrong").status_code == 401
        assert c.post("/api/v1/undo", json={}).status_code == 401
        r = c.get("/?token=s3cret", follow_redirects=False)
        assert r.status_code == 303 and r.headers["location"] == "/"
        assert c.get("/").status_code == 200  # the cookie carries it now
    with TestClient(app) as script:
        assert (
            script.get("/api/v1/next", headers={"authorization": "Bearer s3cret"}).status_code
            == 200
        )


@pytest.mark.slow
def test_console_and_run_share_the_campaign_lease(console, tmp_path):
    con, store = console
    out = cli("run", str(tmp_path / "small.yaml"), "--db", str(tmp_path / "t.db"), input="")
    assert out.returncode == 1 and "web console (tester)" in out.stderr
    from evo0_eval.web.serve import open_console

    with pytest.raises(UserError, match="being run by web console"):
        open_console(store, con.service.campaign_id, "someone else")


def test_serve_needs_a_protocol_or_a_campaign(tmp_path):
    out = cli("serve", "--db", str(tmp_path / "x.db"))
    assert out.returncode == 1 and "PROTOCOL or --campaign" in out.stderr
    assert "Traceback" not in out.stderr


def test_a_loopback_console_refuses_other_host_names(console):
    from fastapi.testclient import TestClient

    from evo0_eval.web.app import create_app

    con, _ = console
    app = create_app(con.service, allowed_hosts=["127.0.0.1", "localhost"])
    with TestClient(app, base_url="http://rebound.example") as evil:
        assert evil.get("/api/v1/next").status_code == 400
        assert evil.post("/api/v1/undo", json={}).status_code == 400
    with TestClient(app, base_url="http://127.0.0.1:8765") as ok:
        assert ok.get("/api/v1/next").status_code == 200
