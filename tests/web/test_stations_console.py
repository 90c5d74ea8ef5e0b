"""`serve --station`: two consoles as two stations of one campaign (SQLite and PostgreSQL):
each shows trials of the cell it holds, writes only there, and a plain console is refused."""

from __future__ import annotations

import pytest

from tests.conftest import write
from tests.web.conftest import PROTOCOL, valid_answer


@pytest.fixture
def stations(tmp_path, db_url):
    from fastapi.testclient import TestClient

    from evo0_eval.campaign import open_campaign
    from evo0_eval.protocol import load_protocol
    from evo0_eval.store.schema.db import open_store
    from evo0_eval.web.serve import open_console

    store = open_store(db_url)
    camp = open_campaign(store, load_protocol(write(tmp_path / "small.yaml", PROTOCOL)))
    consoles = [open_console(store, camp.id, who, station=who) for who in ("north", "south")]
    clients = [TestClient(c.app).__enter__() for c in consoles]
    yield store, camp.id, consoles, clients
    for client, con in zip(clients, consoles):
        client.__exit__(None, None, None)
        con.lease.release()
    store.close()


@pytest.mark.slow
def test_two_console_stations_hold_different_cells(stations):
    from evo0_eval.errors import UserError
    from evo0_eval.web.serve import open_console

    store, cid, _consoles, (north, south) = stations
    a, b = north.get("/api/v1/next").json(), south.get("/api/v1/next").json()
    assert (a["task"], a["condition"], a["level"]) != (b["task"], b["condition"], b["level"])
    r = north.post(f"/api/v1/trials/{b['trial']}/outcome", json={"score": valid_answer(b)})
    assert r.status_code == 409 and "not in the cell station north holds" in r.text
    r = north.post(f"/api/v1/trials/{a['trial']}/outcome", json={"score": valid_answer(a)})
    assert r.status_code == 200, r.text
    status = south.get("/api/v1/status").json()
    assert sorted(s["station"] for s in status["stations"]) == ["north", "south"]
    with pytest.raises(UserError, match=r"being run by station\(s\) north, south"):
        open_console(store, cid, "plain")
    with store.session() as s:
        from evo0_eval.store.schema import models as m

        row = s.get(m.Trial, a["trial"])
        assert row.outcome.station == "north"
