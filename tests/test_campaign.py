"""The campaign API runs a campaign from Python, no CLI: the operator backend fed by
scripted streams and the sim backend, each under the campaign's lease."""

from __future__ import annotations

import io

import pytest
from sqlalchemy import select

from evo0_eval.backends.operator import OperatorBackend
from evo0_eval.backends.terminal import Terminal
from evo0_eval.campaign import open_campaign, run_campaign
from evo0_eval.errors import UserError
from evo0_eval.protocol import load_protocol
from evo0_eval.store.leases import locks
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from tests.conftest import write

TINY = """\
name: tiny
version: 1
seed: 3
policies: {baseline: pi0, compare: [evo0]}
failure_tags: [no_grasp]
tasks:
  - {id: pick, title: Pick, instruction: pick it, trials: 1, setup: "Can on {initial}."}
"""


def _term(script: str) -> tuple[Terminal, io.StringIO, io.StringIO]:
    out, err = io.StringIO(), io.StringIO()
    return Terminal(io.StringIO(script), out, err, interactive=False), out, err


def test_operator_campaign_from_python(tmp_path):
    store = open_store(str(tmp_path / "t.db"))
    loaded = load_protocol(write(tmp_path / "tiny.yaml", TINY))
    camp = open_campaign(store, loaded, operator="ann")
    assert camp.created and camp.pending == 2 and camp.protocol == loaded.protocol
    term, out, _ = _term("\ny\n\n\nn\nno_grasp\nslipped\n")
    result = run_campaign(store, camp, OperatorBackend("ann", term=term))
    assert (result.status, result.done, result.invalid, result.remaining) == ("finished", 2, 0, 0)
    assert out.getvalue().count("Saved.") == 2 and "is complete" in out.getvalue()
    with store.session() as s:
        assert locks.holder(s, camp.id) is None  # released at the end of the run
        rows = s.execute(
            select(m.Outcome.success, m.Outcome.operator, m.Outcome.notes).order_by(m.Outcome.id)
        ).all()
        assert rows == [(True, "ann", ""), (False, "ann", "slipped")]
    with pytest.raises(UserError, match="is finished.*--new"):
        open_campaign(store, loaded, operator="ann")
    assert open_campaign(store, loaded, new=True, operator="ann").id != camp.id


def test_operator_run_that_ends_early_resumes_and_a_held_campaign_is_refused(tmp_path):
    store = open_store(str(tmp_path / "t.db"))
    loaded = load_protocol(write(tmp_path / "tiny.yaml", TINY))
    camp = open_campaign(store, loaded, operator="ann")
    term, out, _ = _term("\ny\n\n\n")  # input ends inside trial 2
    result = run_campaign(store, camp, OperatorBackend("ann", term=term))
    assert (result.status, result.done, result.remaining) == ("ended", 1, 1)
    assert "Input ended" in out.getvalue()
    again = open_campaign(store, loaded, operator="bob")
    assert again.id == camp.id and not again.created and again.pending == 1
    with store.session() as s:
        held = locks.acquire(s, camp.id, "carol")
    with pytest.raises(UserError, match="being run by carol"):
        run_campaign(store, again, OperatorBackend("bob", term=_term("\n")[0]))
    held.release()


def test_sim_campaign_from_python(tmp_path):
    pytest.importorskip("mujoco")
    from evo0_eval.backends.sim.backend import SimBackend
    from tests.backends.sim.conftest import write_protocol

    store = open_store(str(tmp_path / "t.db"))
    loaded = load_protocol(write_protocol(tmp_path, ("centering",), trials=1))
    camp = open_campaign(store, loaded, backend_name="sim", operator="sim")
    backend = SimBackend(
        bindings={"pi0": "scripted:oracle", "evo0": "scripted:oracle"},
        video_dir=tmp_path / "videos",
    )
    result = run_campaign(store, camp, backend)
    assert (result.status, result.done, result.remaining) == ("finished", 2, 0)
    assert result.detail.bindings == {"pi0": "scripted:oracle", "evo0": "scripted:oracle"}
    with store.session() as s:
        assert locks.holder(s, camp.id) is None
        assert s.scalar(select(m.Campaign.finished_at)) is not None
        assert {t.binding for t in s.scalars(select(m.Trial))} == {"scripted:oracle"}
