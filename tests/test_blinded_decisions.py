"""Blinded views never show a decision's direction (issue 21, item 2): while a blinded
campaign is unfinished and not unblinded, `status --format json`, `GET /api/v1/status`, the
dashboard and the export say a decided cell is `decided`, never `better`/`worse` or a policy
name (which policy is winning); once it is unblinded they show the direction. One library
function (`blinding.shown_decision`) decides what every view shows."""

from __future__ import annotations

import json
import re

import pytest

from evo0_eval import stopping
from evo0_eval.campaign import open_campaign
from evo0_eval.protocol import load_protocol
from evo0_eval.scoring import Outcome
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from evo0_eval.store.writes import lookups, outcome_versions
from tests.conftest import cli, import_or_need, write

PROTO = """\
name: hidden
version: 1
seed: 5
blinding: true
policies: {baseline: ctrl_policy, compare: [new_policy]}
stopping: {rule: anytime, n_max: 16}
tasks:
  - {id: pick, title: Pick, instruction: pick it, trials: 16}
  - {id: place, title: Place, instruction: place it, trials: 2, stopping: {rule: none}}
"""
LEAKS = re.compile(r"\b(better|worse)\b|ctrl_policy|new_policy")


@pytest.fixture
def decided(tmp_path):
    """(db path, campaign id): the pick cell decided for new_policy, the place cell pending."""
    db = str(tmp_path / "t.db")
    store = open_store(db)
    camp = open_campaign(store, load_protocol(write(tmp_path / "hidden.yaml", PROTO)))
    with store.session() as s:
        for t in lookups.pending_trials(s, camp.id):
            if t.task != "pick" or t.status != m.PENDING:
                continue
            outcome_versions.record_outcome(s, t, Outcome(success=t.policy == "new_policy"), "ann")
            stopping.settle(
                s, camp.id, camp.protocol, operator="ann", touched=(("pick", None, None), t.pair)
            )
    store.close()
    return db, camp.id


def _pick(cells: list[dict]) -> dict:
    return next(c for c in cells if c["task"] == "pick")


def _unblind(db: str, cid: int) -> None:
    r = cli("unblind", str(cid), "--reason", "safety review", "--operator", "ann", "--db", db)
    assert r.returncode == 0, r.stderr


def test_the_rule_in_one_place():
    from evo0_eval.blinding import shown_decision

    assert shown_decision("better", revealed=False) == "decided"
    assert shown_decision("worse", revealed=False) == "decided"
    assert shown_decision("futile", revealed=False) == "futile"
    assert shown_decision("continue", revealed=False) == "continue"
    assert shown_decision("better", revealed=True) == "better"


def test_status_json_and_export_say_decided_until_unblinded(decided):
    db, cid = decided
    r = cli("status", "--db", db, "--format", "json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["blinded"] and not data["finished"]
    assert _pick(data["cells"])["decision"] == "decided" and not LEAKS.search(r.stdout)
    table = cli("status", "--db", db)
    assert table.returncode == 0 and not LEAKS.search(table.stdout)
    exported = cli("export", "--db", db, "--format", "jsonl")
    assert exported.returncode == 0 and not LEAKS.search(exported.stdout)
    _unblind(db, cid)
    shown = json.loads(cli("status", "--db", db, "--format", "json").stdout)
    assert _pick(shown["cells"])["decision"] == "better" and not shown["blinded"]


def test_the_api_and_the_dashboard_say_decided_until_unblinded(decided):
    import_or_need("fastapi", "the web console needs the 'web' extra")
    import_or_need("httpx", "FastAPI's TestClient needs httpx")
    from fastapi.testclient import TestClient

    from evo0_eval.web.serve import open_console

    db, cid = decided
    store = open_store(db, create=False)
    con = open_console(store, cid, "tester")
    try:
        with TestClient(con.app) as client:
            r = client.get("/api/v1/status")
            assert r.status_code == 200 and _pick(r.json()["cells"])["decision"] == "decided"
            assert not LEAKS.search(r.text)
            for page in ("/dashboard", "/dashboard/cells"):
                html = client.get(page)
                assert html.status_code == 200 and "decided" in html.text
                assert not LEAKS.search(html.text), page
            _unblind(db, cid)
            assert _pick(client.get("/api/v1/status").json()["cells"])["decision"] == "better"
            assert "better" in client.get("/dashboard").text
    finally:
        con.lease.release()
        store.close()
