"""A NUL in the API's text fields (issue 26, item 9) is a one-line 422 that stores
nothing, on SQLite and PostgreSQL alike (PostgreSQL used to answer 409 from the driver)."""

from __future__ import annotations

import pytest
from sqlalchemy import func, select

from evo0_eval.store.schema import models as m
from tests.conftest import write
from tests.web.conftest import PROTOCOL, valid_answer


@pytest.fixture
def api(tmp_path, db_url):
    from fastapi.testclient import TestClient

    from evo0_eval.campaign import open_campaign
    from evo0_eval.protocol import load_protocol
    from evo0_eval.store.schema.db import open_store
    from evo0_eval.web.serve import open_console

    store = open_store(db_url)
    camp = open_campaign(store, load_protocol(write(tmp_path / "small.yaml", PROTOCOL)))
    con = open_console(store, camp.id, "tester")
    with TestClient(con.app) as client:
        yield store, client
    con.lease.release()
    store.close()


def _stored(store) -> tuple[int, int]:
    with store.session() as s:
        return (
            s.scalar(select(func.count()).select_from(m.Outcome)),
            s.scalar(select(func.count()).select_from(m.Trial).where(m.Trial.status == m.INVALID)),
        )


def test_a_nul_in_notes_is_422(api):
    store, client = api
    nxt = client.get("/api/v1/next").json()
    r = client.post(
        f"/api/v1/trials/{nxt['trial']}/outcome",
        json={"score": valid_answer(nxt), "notes": "slid\u0000 off"},
    )
    assert r.status_code == 422, r.text
    assert "notes: the text contains a NUL character" in r.json()["detail"]
    assert _stored(store) == (0, 0)


def test_a_nul_in_an_invalid_reason_is_422(api):
    store, client = api
    nxt = client.get("/api/v1/next").json()
    r = client.post(f"/api/v1/trials/{nxt['trial']}/invalid", json={"reason": "grip\u0000"})
    assert r.status_code == 422, r.text
    assert "reason: the text contains a NUL character" in r.json()["detail"]
    assert _stored(store) == (0, 0)
    ok = client.post(f"/api/v1/trials/{nxt['trial']}/invalid", json={"reason": "grip"})
    assert ok.status_code == 200 and _stored(store) == (0, 1)


def test_a_blank_invalid_reason_is_422_not_a_server_error(api):
    store, client = api
    nxt = client.get("/api/v1/next").json()
    r = client.post(f"/api/v1/trials/{nxt['trial']}/invalid", json={"reason": "   "})
    assert r.status_code == 422 and "say why" in r.json()["detail"]
    assert _stored(store) == (0, 0)
