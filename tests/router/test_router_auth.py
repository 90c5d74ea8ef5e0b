"""Router authentication and connection limits (issue 26, items 6 and 10): the robot's
openpi client presents the router's API key (`Authorization: Api-Key KEY`), one robot
connection drives a running trial, a garbage frame is answered and never fails the trial,
and sockets past the cap (or idle in the handshake) cost no threads for long."""

from __future__ import annotations

import socket

import numpy as np
import pytest

from evo0_eval.store.reads import route_events
from evo0_eval.store.writes import invalidation, lookups, rollouts
from tests.router.peers import droid_observation

KEY = "router-key-for-tests"


@pytest.fixture
def keyed(campaign, peers):
    from evo0_eval.router.server import Router

    store, camp = campaign
    r = Router(store, camp.id, {pid: p.uri for pid, p in peers.items()}, api_key=KEY)
    r.port = r.start()
    yield r
    r.shutdown()


def _robot(port: int, api_key: str | None = KEY):
    from openpi_client.websocket_client_policy import WebsocketClientPolicy

    return WebsocketClientPolicy(host="127.0.0.1", port=port, api_key=api_key)


def _start_next(store, camp):
    with store.session() as s:
        trial = lookups.next_pending(s, camp.id)
        rollouts.start_trial(s, trial, "ann")
        return trial


def _handshake(port: int, auth: bytes) -> bytes:
    """A raw opening handshake with these Authorization bytes; the status line back."""
    with socket.create_connection(("127.0.0.1", port), timeout=30) as s:
        s.sendall(
            b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\n"
            b"Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
            b"Sec-WebSocket-Version: 13\r\nAuthorization: " + auth + b"\r\n\r\n"
        )
        return s.recv(4096).split(b"\r\n", 1)[0]


def test_only_a_robot_presenting_the_key_is_served(campaign, keyed):
    from websockets.exceptions import InvalidStatus

    store, camp = campaign
    for wrong in (None, "not-the-key", KEY + "x"):
        with pytest.raises(InvalidStatus) as refused:
            _robot(keyed.port, wrong)
        assert refused.value.response.status_code == 401
    for raw in ("Api-Key é".encode(), b"Api-Key \xff\xfe", b"Bearer " + KEY.encode()):
        assert _handshake(keyed.port, raw) == b"HTTP/1.1 401 Unauthorized"
    assert _handshake(keyed.port, b"Api-Key " + KEY.encode()) == b"HTTP/1.1 101 Switching Protocols"
    robot = _robot(keyed.port)
    assert robot.get_server_metadata()["server"] == "evo0-eval-router"
    trial = _start_next(store, camp)
    assert robot.infer(droid_observation())["actions"].shape == (10, 8)
    robot._ws.close()
    with store.session() as s:
        assert route_events.route_stats(s, camp.id) == {} or trial.id in route_events.route_stats(
            s, camp.id
        )


def test_one_robot_connection_drives_a_running_trial(campaign, keyed):
    store, camp = campaign
    first, second = _robot(keyed.port), _robot(keyed.port)
    trial = _start_next(store, camp)
    first.infer(droid_observation())
    with pytest.raises(RuntimeError, match=f"trial {trial.id} is driven by another robot"):
        second.infer(droid_observation())
    first.infer(droid_observation())  # the first one goes on undisturbed
    with store.session() as s:
        invalidation.invalidate(s, lookups.get_trial(s, trial.id), "test: next", "ann")
    later = _start_next(store, camp)
    second.infer(droid_observation())  # a new trial: whoever calls first drives it
    with pytest.raises(RuntimeError, match=f"trial {later.id} is driven by another robot"):
        first.infer(droid_observation())
    first._ws.close()
    second._ws.close()
    with store.session() as s:
        assert route_events.route_fault(s, camp.id, trial.id) is None
        assert route_events.route_fault(s, camp.id, later.id) is None


def test_a_garbage_frame_is_answered_and_the_running_trial_goes_on(campaign, keyed, peers):
    from openpi_client import msgpack_numpy

    store, camp = campaign
    robot = _robot(keyed.port)
    trial = _start_next(store, camp)
    calls = sum(p.calls for p in peers.values())
    for garbage in (
        b"\xc1\xc1 not msgpack",
        msgpack_numpy.packb([1, 2, 3]),
        b"",
        b"\x85\xa1a",
    ):  # a map cut short
        robot._ws.send(garbage)
        answer = robot._ws.recv(timeout=30)
        assert isinstance(answer, str) and "cannot read this request frame" in answer, answer
        assert "the running trial goes on" in answer
    assert sum(p.calls for p in peers.values()) == calls  # nothing was forwarded
    actions = robot.infer(droid_observation())["actions"]
    assert float(np.unique(actions).item()) == {"pi0": 1.0, "evo0": 2.0}[trial.policy]
    robot._ws.close()
    keyed.shutdown()
    with store.session() as s:
        assert route_events.route_fault(s, camp.id, trial.id) is None
        assert lookups.get_trial(s, trial.id).status == "pending"


def _wait_for(predicate) -> bool:
    """Poll a condition the server reaches on its own thread (bounded; not a timing check)."""
    import time

    for _ in range(600):
        if predicate():
            return True
        time.sleep(0.05)
    return False


def test_sockets_past_the_cap_are_refused_at_accept(campaign, peers):
    from websockets.exceptions import InvalidStatus

    from evo0_eval.router.gate import RouterLimits
    from evo0_eval.router.server import Router

    store, camp = campaign
    router = Router(
        store,
        camp.id,
        {pid: p.uri for pid, p in peers.items()},
        limits=RouterLimits(max_connections=2),
    )
    port = router.start()
    idle = [socket.create_connection(("127.0.0.1", port), timeout=30) for _ in range(2)]
    try:
        assert _wait_for(lambda: router.gate.open_connections == 2)
        with pytest.raises(InvalidStatus) as refused:
            _robot(port, None)
        assert refused.value.response.status_code == 503
    finally:
        for s in idle:
            s.close()
    assert _wait_for(lambda: router.gate.open_connections == 0)
    robot = _robot(port, None)
    assert robot.get_server_metadata()["server"] == "evo0-eval-router"
    robot._ws.close()
    router.shutdown()


def test_a_socket_idle_in_the_handshake_is_closed(campaign, peers):
    from evo0_eval.router.gate import RouterLimits
    from evo0_eval.router.server import Router

    store, camp = campaign
    router = Router(
        store,
        camp.id,
        {pid: p.uri for pid, p in peers.items()},
        limits=RouterLimits(open_timeout_s=0.3),
    )
    port = router.start()
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=30) as s:
            s.sendall(b"GET / HTTP/1.1\r\n")  # and never the rest
            got = b""
            while chunk := s.recv(4096):  # until the router closes it
                got += chunk
        assert b" 101 " not in got
        assert _wait_for(lambda: router.gate.open_connections == 0)
    finally:
        router.shutdown()


def test_the_route_command_keys_every_bind_beyond_loopback(monkeypatch):
    from evo0_eval.cli.route_cmds import robot_key

    monkeypatch.delenv("EVO0_EVAL_ROUTER_KEY", raising=False)
    assert robot_key("127.0.0.1", "EVO0_EVAL_ROUTER_KEY") == (None, "")
    key, line = robot_key("0.0.0.0", "EVO0_EVAL_ROUTER_KEY")
    assert key and len(key) >= 32 and key in line and "api_key=" in line
    assert robot_key("192.168.1.5", "EVO0_EVAL_ROUTER_KEY")[0] not in (None, key)
    monkeypatch.setenv("EVO0_EVAL_ROUTER_KEY", "fixed")
    assert robot_key("127.0.0.1", "EVO0_EVAL_ROUTER_KEY")[0] == "fixed"
    assert robot_key("0.0.0.0", "EVO0_EVAL_ROUTER_KEY")[0] == "fixed"
