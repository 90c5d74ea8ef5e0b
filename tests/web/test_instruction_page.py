"""The console shows each trial's instruction — the level's words where a condition changes
them, with the note — through the page and the API, never the policy."""

from __future__ import annotations

import pytest

from tests.conftest import write

WORDED = """\
name: worded
version: 1
seed: 3
policies: {baseline: ctrl_policy, compare: [new_policy]}
tasks:
  - {id: pick, title: Pick task, instruction: pick it, trials: 1}
conditions:
  - {id: language, title: Language, instruction: "{instruction} <b>now</b>"}
"""


@pytest.fixture
def worded_client(tmp_path):
    from fastapi.testclient import TestClient

    from evo0_eval.campaign import open_campaign
    from evo0_eval.protocol import load_protocol
    from evo0_eval.store.schema.db import open_store
    from evo0_eval.web.serve import open_console

    store = open_store(str(tmp_path / "t.db"))
    camp = open_campaign(store, load_protocol(write(tmp_path / "w.yaml", WORDED)))
    con = open_console(store, camp.id, "tester")
    with TestClient(con.app) as c:
        yield c
    con.lease.release()
    store.close()


def test_the_trial_page_and_api_show_the_changed_instruction(worded_client):
    nxt = worded_client.get("/api/v1/next").json()
    assert nxt["instruction"] == "pick it <b>now</b>"
    assert nxt["instruction_note"] == "this condition's instruction; the task's: pick it"
    page = worded_client.get("/").text
    assert "pick it &lt;b&gt;now&lt;/b&gt; <small>(this condition&#39;s instruction" in page
    assert "ctrl_policy" not in page and "new_policy" not in page
