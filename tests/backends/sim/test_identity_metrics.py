"""Sim runs: each trial's rollout duration, policy calls and latency come from the policy
loop into the outcome, the report's duration table and the export; a remote policy's server
fingerprint is recorded before trial 1, and a server that comes back with other metadata
mid-campaign stops the run with one line naming the binding (unless the protocol allows
it). One scene, loopback only."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pytest
from rich.console import Console

from evo0_eval.backends.sim.runner import run_sim_campaign
from evo0_eval.errors import UserError
from evo0_eval.policies import wire
from evo0_eval.policies.base import Observation
from evo0_eval.policies.identity import identify
from evo0_eval.policies.scripted import make_scripted
from evo0_eval.store.reads.identities import identities
from evo0_eval.store.schema import models as m
from tests.backends.sim.conftest import new_campaign, write_protocol
from tests.conftest import cli
from tests.policies.wsserver import PolicyServer

pytestmark = pytest.mark.sim
OPTIONS = "#test_double=1&image_keys=&retries=1&backoff_s=0"


def _run(tmp_path, path, bindings=None):
    store, cid, protocol = new_campaign(tmp_path, path)
    summary = run_sim_campaign(
        store,
        cid,
        protocol,
        bindings=bindings or {},
        video_dir=tmp_path / "videos",
        console=Console(file=io.StringIO()),
        max_consecutive_invalid=100,
    )
    return store, cid, summary


def _trials(store, cid) -> list[m.Trial]:
    from sqlalchemy import select

    with store.session() as s:
        rows = s.scalars(select(m.Trial).where(m.Trial.campaign_id == cid)).all()
        for t in rows:
            _ = t.outcome
        s.expunge_all()
        return sorted(rows, key=lambda t: t.seq)


def test_sim_metrics_come_from_the_policy_loop_into_report_and_export(tmp_path):
    path = write_protocol(tmp_path, ("centering",), trials=1)
    store, cid, summary = _run(tmp_path, path)
    assert summary.done == 2
    done = _trials(store, cid)
    for t in done:
        extra = t.outcome.extra
        assert extra["duration_s"] == extra["sim_time_s"] > 0
        assert extra["policy_calls"] == extra["steps"]  # a scripted policy: one act() a step
        assert 0 < extra["latency_p50_ms"] <= extra["latency_p95_ms"]
        assert "act_ms" not in extra
    db = str(tmp_path / "t.db")
    rows = list(csv.DictReader(io.StringIO(cli("export", "--db", db).stdout)))
    by_id = {t.id: t for t in done}
    for row in rows:
        extra = by_id[int(row["trial"])].outcome.extra
        assert float(row["duration_s"]) == extra["duration_s"]
        assert int(row["policy_calls"]) == extra["policy_calls"]
        assert float(row["latency_p95_ms"]) == extra["latency_p95_ms"]
    report = json.loads(cli("report", "--db", db, "--format", "json", "--out", "-").stdout)
    durations = {r["policy"]: r for r in report["durations"]}
    for policy in ("pi0", "evo0"):
        mine = [t.outcome.extra for t in done if t.policy == policy]
        r = durations[policy]
        assert r["trials"] == 1 and r["calls_total"] == sum(e["policy_calls"] for e in mine)
        assert r["duration_median_s"] == pytest.approx(np.median([e["duration_s"] for e in mine]))
        assert r["clamps_total"] is None  # no safety block: not counted, not zero
    md = cli("report", "--db", db, "--format", "md", "--out", "-").stdout
    assert "### simtest: duration" in md


class Oracle:
    """A served scripted oracle (DROID keys, the client's episode count as the trial)."""

    def __init__(self):
        self.oracle, self.episode = make_scripted("scripted:oracle"), None

    def __call__(self, request: dict, n: int):
        if request["episode"] != self.episode:
            self.oracle.reset("", request["prompt"])
            self.episode = request["episode"]
        state = np.concatenate(
            [request["observation/joint_position"], request["observation/gripper_position"]]
        )
        obs = Observation({}, state, request["prompt"], privileged=request["privileged"])
        return {"actions": self.oracle.act(obs)[None].astype(np.float32)}


class Redeployed(PolicyServer):
    """After `at` requests the server process is replaced by one with other metadata: the
    open connection drops, and the next connect reads the new metadata frame."""

    def __init__(self, at: int):
        super().__init__(Oracle(), metadata={"policy_name": "pi0", "config": "droid"})
        self.at, self.first = at, dict(self.metadata)

    def _handle(self, ws) -> None:
        from websockets.exceptions import ConnectionClosed

        ws.send(wire.packb(self.metadata))
        try:
            for frame in ws:
                self.requests.append(request := wire.unpackb(frame))
                if len(self.requests) == self.at:
                    self.metadata = {**self.first, "checkpoint_sha256": "beef" * 8}
                    ws.close()
                    return
                ws.send(wire.packb(self.responder(request, len(self.requests) - 1)))
        except ConnectionClosed:
            return


def _served(tmp_path, extra: str = ""):
    path = write_protocol(tmp_path, ("centering",), trials=2, extra=extra)
    server = Redeployed(at=30)
    return path, server, {"pi0": f"{server.uri}{OPTIONS}"}


@pytest.mark.slow  # two sim trials per policy over a served oracle
def test_a_redeployed_server_mid_campaign_stops_the_sim_run_with_one_line(tmp_path):
    path, server, bindings = _served(tmp_path)
    store, cid, protocol = new_campaign(tmp_path, path)
    with pytest.raises(UserError) as err:
        run_sim_campaign(
            store,
            cid,
            protocol,
            bindings=bindings,
            console=Console(file=io.StringIO()),
            max_consecutive_invalid=100,
        )
    line = str(err.value)
    assert "\n" not in line and "pi0" in line and server.uri in line
    assert "not the one this campaign started with" in line and "test_double" not in line
    with store.session() as s:
        seen = identities(s, cid)
    first = identify(server.first).fingerprint
    assert seen[0].policy == "pi0" and seen[0].fingerprint == first  # before trial 1
    assert seen[0].face == "sim" and not seen[0].changed
    assert [(x.changed, x.allowed, x.checkpoint) for x in seen[1:]] == [(True, False, "beef" * 8)]
    pi0 = [t for t in _trials(store, cid) if t.policy == "pi0"]
    assert [t.status for t in pi0 if t.replaces_id is None] == ["invalid", "pending"]


@pytest.mark.slow
def test_an_allowed_redeploy_is_recorded_and_the_run_goes_on(tmp_path):
    path, server, bindings = _served(tmp_path, "identity: {allow_change: [pi0]}\n")
    store, cid, summary = _run(tmp_path, path, bindings)
    assert (summary.done, summary.invalid, summary.stopped_reason) == (3, 1, "")  # goes on
    with store.session() as s:
        seen = identities(s, cid)
    assert [(x.changed, x.allowed) for x in seen] == [(False, True), (True, True)]
    assert seen[1].fingerprint == identify(server.metadata).fingerprint
