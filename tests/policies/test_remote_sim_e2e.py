"""End to end: `evo0-eval run --backend sim` with π0 bound to a websocket server (in this
test process) that serves the scripted oracle over openpi's wire format."""

from __future__ import annotations

import numpy as np
import pytest
from sqlalchemy import select
from wsserver import DIE, PolicyServer

from evo0_eval.policies.base import Observation
from evo0_eval.policies.scripted import make_scripted
from evo0_eval.store.schema import models as m
from evo0_eval.store.schema.db import open_store
from tests.conftest import cli, import_or_need, needs

import_or_need("mujoco")
pytestmark = [pytest.mark.sim, pytest.mark.slow]

PROTOCOL = """\
name: remote-e2e
version: "1"
seed: 5
policies: {baseline: pi0, compare: [evo0]}
tasks:
  - {id: can_shelf, title: Can to shelf, instruction: put the can on the shelf, trials: 2,
     sim: {scene: can_shelf}}
"""


class ServedOracle:
    """The server side: DROID-layout request → scripted oracle → a (1, 5) action chunk."""

    def __init__(self, die_at: int | None = None):
        self.oracle, self.episode, self.die_at = make_scripted("scripted:oracle"), None, die_at

    def __call__(self, request: dict, n: int):
        if n == self.die_at:
            return DIE
        if request["episode"] != self.episode:  # the client's reset() count: a new trial
            self.oracle.reset("", request["prompt"])
            self.episode = request["episode"]
        state = np.concatenate(
            [request["observation/joint_position"], request["observation/gripper_position"]]
        )
        obs = Observation(
            images={}, state=state, instruction=request["prompt"], privileged=request["privileged"]
        )
        return {
            "actions": self.oracle.act(obs)[None].astype(np.float32),
            "server_timing": {"infer_ms": 0.1},
        }


def trials(db) -> list[m.Trial]:
    store = open_store(str(db))
    with store.session() as s:
        rows = s.scalars(select(m.Trial).order_by(m.Trial.seq)).all()
        for t in rows:
            _ = t.outcome  # load before the session closes
        s.expunge_all()
        return rows


def run_campaign(tmp_path, server_uri: str):
    proto = tmp_path / "p.yaml"
    proto.write_text(PROTOCOL)
    db = tmp_path / "t.db"
    result = cli(
        "run",
        str(proto),
        "--backend",
        "sim",
        "--db",
        str(db),
        "--policy",
        f"pi0={server_uri}",
        "--policy",
        "evo0=scripted:oracle",
        timeout=240,
    )
    return result, trials(db)


def test_campaign_through_the_websocket_server(tmp_path):
    from tests.backends.sim.conftest import rendering_problem

    if rendering_problem():
        needs(
            "headless OpenGL (EGL)", f"the remote policy needs camera images: {rendering_problem()}"
        )
    with PolicyServer(ServedOracle()) as server:
        uri = f"{server.uri}#test_double=true"
        result, rows = run_campaign(tmp_path, uri)
    assert result.returncode == 0, result.stderr
    assert [t.status for t in rows] == ["done"] * 4
    remote = [t for t in rows if t.policy == "pi0"]
    assert all(t.binding == uri and t.outcome.success for t in remote)
    first = server.requests[0]
    for key in ("observation/exterior_image_1_left", "observation/wrist_image_left"):
        assert (
            first[key].shape == (224, 224, 3)
            and first[key].dtype == np.uint8
            and first[key].std() > 0
        )
    assert first["prompt"] == "put the can on the shelf"
    # episode 1 is the preflight's single act() before trial 1; then one reset per trial
    assert {r["episode"] for r in server.requests} == {1, 2, 3}
    assert sum(r["episode"] == 1 for r in server.requests) == 1
    calls = sum(t.outcome.extra["policy_calls"] for t in remote)
    assert calls == len(server.requests) - 1 and all(
        len(t.outcome.extra["latency_ms"]) == t.outcome.extra["policy_calls"] for t in remote
    )
    import json

    report = json.loads(
        cli("report", "--db", str(tmp_path / "t.db"), "--format", "json", "--out", "-").stdout
    )
    (lat,) = report["latency"]
    assert (lat["policy"], lat["calls"]) == ("pi0", calls) and 0 < lat["p50_ms"] <= lat["p95_ms"]
    assert any("latency over" in n for n in report["notes"])


def test_server_dying_mid_campaign_invalidates_its_trials_and_the_campaign_goes_on(tmp_path):
    with PolicyServer(ServedOracle(die_at=20)) as server:
        uri = f"{server.uri}#test_double=1&image_keys=&retries=2&backoff_s=0.05"
        result, rows = run_campaign(tmp_path, uri)
    assert result.returncode == 0, result.stderr
    original = [t for t in rows if t.replaces_id is None]
    assert all(t.status == "done" and t.outcome.success for t in original if t.policy == "evo0")
    remote = [t for t in original if t.policy == "pi0"]
    assert [t.status for t in remote] == ["invalid", "invalid"]
    reasons = sorted(t.invalid_reason for t in remote)
    assert any("dropped the connection mid-session" in r for r in reasons), reasons
    assert any("connection refused (2 tries)" in r for r in reasons), reasons
    assert all(uri in r for r in reasons)  # the binding is named with the reason
    replacements = [t for t in rows if t.replaces_id is not None]
    assert len(replacements) == 2 and all(t.status == "pending" for t in replacements)
