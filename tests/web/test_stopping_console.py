"""Sequential stopping in the web console: the rule runs after each outcome stored through
the API or a page, exactly as in the terminal session; a decided cell's rest is skipped."""

from __future__ import annotations

import re

import pytest

from evo0_eval.store.schema import models as m
from tests.conftest import write
from tests.web.conftest import POLICIES

PROTO = """\
name: seqweb
version: 1
seed: 3
blinding: {blind}
policies: {{baseline: ctrl_policy, compare: [new_policy]}}
stopping: {{rule: anytime, n_max: 16}}
tasks:
  - {{id: pick, title: Pick, instruction: pick it, trials: 16}}
  - {{id: place, title: Place, instruction: place it, trials: 2, stopping: {{rule: none}}}}
"""


@pytest.fixture(params=["true", "false"])
def seq(request, tmp_path):
    """(client, store, blind): a console on a campaign whose `pick` cell stops early."""
    from fastapi.testclient import TestClient

    from evo0_eval.campaign import open_campaign
    from evo0_eval.protocol import load_protocol
    from evo0_eval.store.schema.db import open_store
    from evo0_eval.web.serve import open_console

    store = open_store(str(tmp_path / "t.db"))
    path = write(tmp_path / "seq.yaml", PROTO.format(blind=request.param))
    camp = open_campaign(store, load_protocol(path))
    con = open_console(store, camp.id, "tester")
    with TestClient(con.app) as c:
        yield c, store, request.param == "true"
    con.lease.release()
    store.close()


def policy_of(store, trial_id: int) -> str:
    with store.session() as s:
        return s.get(m.Trial, trial_id).policy


def test_a_dominated_cell_stops_early_through_the_api(seq):
    client, store, blind = seq
    lines, seen = [], []
    while (r := client.get("/api/v1/next")).status_code == 200:
        nxt = r.json()
        seen.append(nxt["task"])
        won = policy_of(store, nxt["trial"]) == "new_policy"  # always succeeds; ctrl fails
        out = client.post(f"/api/v1/trials/{nxt['trial']}/outcome", json={"score": won})
        assert out.status_code == 200, out.text
        body = out.json()
        assert isinstance(body["stopping"], list)
        lines += body["stopping"]
        assert len(seen) < 40
    assert r.status_code == 204
    assert "continue (pair 1/16)" in lines
    decided = [ln for ln in lines if "DECIDED after" in ln]
    assert len(decided) == 1 and "the cell stops" in decided[0]
    assert ("new_policy is better" in decided[0]) == (not blind)
    if blind:
        assert not any(p in ln for ln in lines for p in POLICIES)
    pairs = int(re.search(r"after (\d+) pairs", decided[0]).group(1))
    assert pairs < 16
    status = client.get("/api/v1/status").json()
    cells = {c["task"]: c for c in status["cells"]}
    assert cells["pick"]["decision"] == "better"
    assert cells["pick"]["skipped"] == 32 - cells["pick"]["done"] > 0
    assert cells["pick"]["pending"] == 0 and cells["place"]["done"] == 4
    assert status["finished"]
    with store.session() as s:
        skipped = [t for t in s.query(m.Trial).all() if t.status == m.SKIPPED]
    assert len(skipped) == cells["pick"]["skipped"] and all(t.task == "pick" for t in skipped)
    assert seen.count("place") == 4  # the stopping rule never touches the other cell


@pytest.mark.slow
def test_the_page_flash_shows_the_stopping_line(seq):
    client, _store, _blind = seq
    page = client.get("/")
    csrf = re.search(r'name="csrf" value="([^"]+)"', page.text).group(1)
    for _ in range(40):
        nxt = client.get("/api/v1/next").json()
        if nxt["task"] == "pick":
            break
        client.post(f"/api/v1/trials/{nxt['trial']}/outcome", json={"score": True})
    first = nxt["trial"]
    client.post(f"/api/v1/trials/{first}/outcome", json={"score": True})
    nxt = client.get("/api/v1/next").json()
    assert nxt["task"] == "pick"  # the pair's other trial
    r = client.post(
        f"/trials/{nxt['trial']}/outcome", data={"csrf": csrf, "success": "y", "key": "k1"}
    )
    assert r.status_code == 200 and "Saved." in r.text  # followed the 303
    assert "Stopping rule: continue (pair 1/16)" in r.text
