"""Policy-server identity through the router: each server's metadata fingerprint is recorded
before trial 1 and at every reconnect; a server that comes back with other metadata stops the
router with one line naming the binding (the robot and the trial see only neutral words),
unless the protocol allows the change. Real openpi peers and a real openpi client, loopback."""

from __future__ import annotations

import pytest

from evo0_eval.policies.identity import identify
from evo0_eval.router.upstream import CHANGED
from evo0_eval.store.reads import route_events
from evo0_eval.store.reads.identities import identities
from evo0_eval.store.writes import lookups, rollouts
from tests.conftest import cli, write
from tests.router.conftest import ROUTED
from tests.router.peers import droid_observation

OPTIONS = "#retries=1&backoff_s=0&timeout_s=20"


def _router(store, camp, peers, lines=None):
    from evo0_eval.router.server import Router

    bindings = {pid: f"{p.uri}{OPTIONS}" for pid, p in peers.items()}
    return Router(store, camp.id, bindings, log=(lines if lines is not None else []).append)


def _start(store, camp, policy: str) -> int:
    with store.session() as s:
        trial = next(t for t in lookups.pending_trials(s, camp.id) if t.policy == policy)
        rollouts.start_trial(s, trial, "ann")
        return trial.id


def _robot(port: int):
    from openpi_client.websocket_client_policy import WebsocketClientPolicy

    return WebsocketClientPolicy(host="127.0.0.1", port=port)


def _seen(store, camp):
    with store.session() as s:
        return identities(s, camp.id)


def _redeploy(peer) -> dict:
    """The same server process answering with another checkpoint's metadata."""
    peer.metadata = {**peer.metadata, "checkpoint_sha256": "c0ffee" * 4}
    return peer.metadata


def test_fingerprints_are_recorded_before_trial_one(campaign, peers):
    store, camp = campaign
    router = _router(store, camp, peers)
    assert router.identity.preflight() == []
    seen = {x.policy: x for x in _seen(store, camp)}
    assert sorted(seen) == ["evo0", "pi0"]
    for pid, peer in peers.items():
        assert seen[pid].fingerprint == identify(peer.metadata).fingerprint
        assert seen[pid].binding == f"{peer.uri}{OPTIONS}" and seen[pid].face == "router"
        assert not seen[pid].changed and seen[pid].checkpoint is None
    assert seen["pi0"].fingerprint != seen["evo0"].fingerprint


def test_a_changed_server_mid_campaign_stops_the_router_with_one_line(campaign, peers):
    store, camp = campaign
    lines: list[str] = []
    router = _router(store, camp, peers, lines)
    router.identity.preflight()
    port = router.start()
    try:
        trial = _start(store, camp, "evo0")
        robot = _robot(port)
        assert float(robot.infer(droid_observation())["actions"][0, 0]) == 2.0
        robot._ws.close()
        _redeploy(peers["evo0"])
        robot = _robot(port)  # a new robot connection: the router reconnects upstream
        with pytest.raises(RuntimeError, match=f"failed during trial {trial}"):
            robot.infer(droid_observation())
        robot._ws.close()
    finally:
        router.shutdown()
    stop = [line for line in lines if "the server bound to" in line]
    assert len(stop) == 1 and stop == [router.identity.stopped]
    assert "evo0" in stop[0] and peers["evo0"].uri in stop[0] and "\n" not in stop[0]
    assert "timeout_s" not in stop[0]  # the binding's endpoint, not its client options
    with store.session() as s:
        fault = route_events.route_fault(s, camp.id, trial)
    assert fault == CHANGED and "evo0" not in fault and "127.0.0.1" not in fault
    changed = [x for x in _seen(store, camp) if x.changed]
    assert [(x.policy, x.allowed, x.checkpoint) for x in changed] == [("evo0", False, "c0ffee" * 4)]


def test_a_change_between_router_sessions_refuses_to_start(tmp_path, campaign, peers):
    store, camp = campaign
    _router(store, camp, peers).identity.preflight()
    _redeploy(peers["pi0"])
    args = ["route", "--campaign", str(camp.id), "--db", str(tmp_path / "t.db")]
    for pid, peer in peers.items():
        args += ["--policy", f"{pid}={peer.uri}{OPTIONS}"]
    res = cli(*args)
    assert res.returncode == 1
    (line,) = res.stderr.strip().splitlines()
    assert "pi0" in line and peers["pi0"].uri in line and "not the one" in line


@pytest.fixture
def allowing(tmp_path):
    from evo0_eval.campaign import open_campaign
    from evo0_eval.protocol import load_protocol
    from evo0_eval.store.schema.db import open_store

    text = ROUTED + "identity: {allow_change: [evo0]}\n"
    store = open_store(str(tmp_path / "a.db"))
    camp = open_campaign(store, load_protocol(write(tmp_path / "a.yaml", text)), operator="ann")
    yield store, camp
    store.close()


def test_an_allowed_change_is_recorded_and_routing_goes_on(allowing, peers):
    store, camp = allowing
    router = _router(store, camp, peers)
    router.identity.preflight()
    port = router.start()
    try:
        _start(store, camp, "evo0")
        new = identify(_redeploy(peers["evo0"]))
        robot = _robot(port)
        for _ in range(2):
            assert float(robot.infer(droid_observation())["actions"][0, 0]) == 2.0
        robot._ws.close()
    finally:
        router.shutdown()
    assert not router.identity.stopped
    last = _seen(store, camp)[-1]
    assert (last.policy, last.fingerprint, last.changed, last.allowed) == (
        "evo0",
        new.fingerprint,
        True,
        True,
    )
