"""Fixtures for the console: a small campaign (rings, binary and staged cells, blinded)
with its lease held by a console service, and a TestClient on the app."""

from __future__ import annotations

import pytest

from tests.conftest import SMALL, import_or_need, write

import_or_need("fastapi", "the web console needs the 'web' extra")
import_or_need("httpx", "FastAPI's TestClient needs httpx")

POLICIES = ("ctrl_policy", "new_policy")  # names that appear nowhere else on a page
PROTOCOL = SMALL.replace(
    "{baseline: pi0, compare: [evo0]}", "{baseline: ctrl_policy, compare: [new_policy]}"
)
assert PROTOCOL != SMALL


@pytest.fixture
def console(tmp_path):
    """(console, store): the service holds the campaign's lease, released at teardown."""
    from evo0_eval.campaign import open_campaign
    from evo0_eval.protocol import load_protocol
    from evo0_eval.store.schema.db import open_store
    from evo0_eval.web.serve import open_console

    store = open_store(str(tmp_path / "t.db"))
    camp = open_campaign(store, load_protocol(write(tmp_path / "small.yaml", PROTOCOL)))
    con = open_console(store, camp.id, "tester")
    yield con, store
    con.lease.release()
    store.close()


@pytest.fixture
def client(console):
    from fastapi.testclient import TestClient

    con, _ = console
    with TestClient(con.app) as c:
        yield c


def next_of_kind(client, kind: str, answer):
    """Score trials (with a valid answer) until the next one has score kind `kind`."""
    for _ in range(40):
        nxt = client.get("/api/v1/next").json()
        if nxt["score"]["kind"] == kind:
            return nxt
        r = client.post(f"/api/v1/trials/{nxt['trial']}/outcome", json={"score": answer(nxt)})
        assert r.status_code == 200, r.text
    raise AssertionError(f"no {kind} trial")


def valid_answer(nxt):
    kind = nxt["score"]["kind"]
    if kind == "binary":
        return True
    if kind == "rings":
        return 3
    return [True] * len(nxt["score"]["stages"])
