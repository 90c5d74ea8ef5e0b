"""The router's safety limits end to end: a real openpi client (WebsocketClientPolicy, and
openpi's ActionChunkBroker over it) against the router, whose policy server sends
out-of-range, NaN, huge-jump and too-long chunks; clamp, hold and stop as the robot sees
them; the stop from another process (an `estop` event in the store), the trial invalid
through the service, the explicit resume, and the counts stored per trial."""

from __future__ import annotations

import numpy as np
import pytest

from evo0_eval.service import Conflict, OperatorService
from evo0_eval.service import safety as svc_safety
from evo0_eval.store.reads import safety as safety_reads
from evo0_eval.store.schema import models as m
from tests.conftest import write
from tests.router.conftest import ROUTED
from tests.router.peers import OpenpiPeer, droid_observation

DIM = 8
LIMITS = "".join("    - {min: -1.0, max: 1.0, max_step: 0.2}\n" for _ in range(DIM))


def good(start: float = 0.0, rows: int = 4) -> np.ndarray:
    return np.repeat((start + 0.05 * np.arange(rows, dtype=np.float32))[:, None], DIM, axis=1)


BAD = {
    "range": lambda: good(0.1) + np.array([0, 0, 0, 5.0])[:, None],  # row 3 out of range
    "nan": lambda: np.where(np.eye(4, DIM) > 0, np.nan, good(0.1)).astype(np.float32),
    "jump": lambda: good(0.8),  # within range, far from the last executed step
    "long": lambda: good(0.1, rows=12),
    "shape": lambda: np.zeros((4, 3), np.float32),
}


class Script:
    """A policy server's replies in order: one chunk per call, the last one repeated."""

    def __init__(self, chunks):
        self.chunks = list(chunks)
        self.sent = 0

    def __call__(self, obs) -> bytes:
        from openpi_client import msgpack_numpy

        chunk = self.chunks[min(self.sent, len(self.chunks) - 1)]
        self.sent += 1
        return msgpack_numpy.packb({"actions": np.asarray(chunk)})


def setup(tmp_path, mode: str, chunks, hold: str = "last"):
    from evo0_eval.campaign import open_campaign
    from evo0_eval.protocol import load_protocol
    from evo0_eval.router.server import Router
    from evo0_eval.store.schema.db import open_store

    text = ROUTED.replace("blinding: true", "blinding: false") + (
        f"safety:\n  on_violation: {mode}\n  max_chunk: 8\n  hold: {hold}\n  dims:\n{LIMITS}"
    )
    store = open_store(str(tmp_path / "t.db"))
    camp = open_campaign(store, load_protocol(write(tmp_path / "s.yaml", text)), operator="ann")
    script = Script(chunks)
    peers = {pid: OpenpiPeer(pid, 0.0, reply=script) for pid in ("pi0", "evo0")}
    router = Router(store, camp.id, {pid: p.uri for pid, p in peers.items()}, flush_every=1)
    port = router.start()
    service = OperatorService(store, camp.id, "ann", face="console")
    return store, camp, router, port, peers, service, script


def robot(port):
    from openpi_client.websocket_client_policy import WebsocketClientPolicy

    return WebsocketClientPolicy(host="127.0.0.1", port=port)


@pytest.fixture
def rig(tmp_path):
    made = []

    def make(*args, **kw):
        got = setup(tmp_path, *args, **kw)
        made.append(got)
        return got

    yield make
    for store, _camp, router, _port, peers, _svc, _s in made:
        router.shutdown()
        for p in peers.values():
            p.kill()
        store.close()


def test_clamp_sends_every_bad_chunk_inside_the_limits_and_counts_each(rig):
    chunks = [good(), BAD["range"](), BAD["jump"](), BAD["long"](), BAD["nan"](), BAD["shape"]()]
    store, camp, router, port, _peers, service, _ = rig("clamp", chunks)
    trial = service.current()
    service.start(trial.id)
    client = robot(port)
    got = [client.infer(droid_observation())["actions"] for _ in chunks]
    assert np.array_equal(got[0], good())
    assert got[1].max() <= 1.0 + 1e-6  # range: clamped to max
    assert got[1][3, 3] == pytest.approx(0.4)  # 5.25: to max 1.0, then one step from 0.2
    assert got[2][0, 0] == pytest.approx(got[1][-1, 0] + 0.2)  # jump: one step from the last
    assert got[3].shape == (8, DIM)  # too long: cut to max_chunk
    assert np.allclose(got[4], got[3][-1]) and got[4].shape == got[3].shape  # NaN: held
    assert np.allclose(got[5], got[3][-1])  # wrong shape: held
    for chunk in got:
        assert np.all(np.isfinite(chunk)) and np.all(np.abs(np.diff(chunk, axis=0)) <= 0.2 + 1e-6)
    client._ws.close()
    router.shutdown()
    with store.session() as s:
        rec = safety_reads.trial_counts(s, [camp.id])[trial.id]
    assert rec["chunks"] == 6 and rec["clamped"] == 3 and rec["held"] == 2
    # step: the range chunk's 5.25, the jump, and the long chunk's start back at 0.1
    assert rec["violations"] == {"range": 1, "step": 3, "length": 1, "nonfinite": 1, "shape": 1}


def test_hold_keeps_the_robot_still_through_a_chunk_broker_loop(rig):
    """The robot loop of openpi's ActionChunkBroker (one call per `action_horizon` steps,
    row i of the chunk at step i; the broker itself needs dm-tree, which openpi-client's
    --no-deps install leaves out)."""
    store, camp, router, port, _peers, service, _ = rig("hold", [good(), BAD["range"](), good(0.2)])
    trial = service.current()
    service.start(trial.id)
    client, steps = robot(port), []
    for _ in range(3):
        chunk = client.infer(droid_observation())["actions"]
        steps += [chunk[i] for i in range(4)]
    assert np.allclose(steps[0:4], good())
    assert np.allclose(steps[4:8], good()[-1])  # the held chunk: the last executed step
    assert np.allclose(steps[8:12], good(0.2))  # the next good chunk goes through
    router.shutdown()
    with store.session() as s:
        rec = safety_reads.trial_counts(s, [camp.id])[trial.id]
        assert safety_reads.stop_in_force(s, camp.id) is None  # a hold is no stop
    assert rec["held"] == 1 and rec["clamped"] == 0 and rec["chunks"] == 3


def test_a_nan_first_chunk_with_nothing_to_hold_sends_no_action(rig):
    _store, _camp, _router, port, _peers, service, _ = rig("hold", [BAD["nan"](), good()])
    service.start(service.current().id)
    client = robot(port)
    with pytest.raises(RuntimeError, match="no action was sent"):
        client.infer(droid_observation())
    assert np.array_equal(client.infer(droid_observation())["actions"], good())


def test_zeros_hold_answers_even_the_first_chunk(rig):
    _store, _camp, _router, port, _peers, service, _ = rig("hold", [BAD["nan"]()], hold="zeros")
    service.start(service.current().id)
    assert np.array_equal(robot(port).infer(droid_observation())["actions"], np.zeros((4, DIM)))


def test_stop_holds_forwards_nothing_invalidates_the_trial_and_needs_a_resume(rig):
    store, camp, router, port, peers, service, script = rig("stop", [good(), BAD["jump"](), good()])
    trial = service.current()
    service.start(trial.id)
    client = robot(port)
    assert np.array_equal(client.infer(droid_observation())["actions"], good())
    held = client.infer(droid_observation())["actions"]  # the jump: stopped
    assert np.allclose(held, good()[-1])
    asked = script.sent
    for _ in range(3):  # every later call: the hold, and the policy server is not asked
        assert np.allclose(client.infer(droid_observation())["actions"], good()[-1])
    assert script.sent == asked
    with store.session() as s:
        stop = safety_reads.stop_in_force(s, camp.id)
    assert stop.source == "router" and stop.trial_id == trial.id
    assert (
        stop.reason
        == "safety stop: a jump between steps (dimension 0, row 0 (from the last chunk))"
    )
    # the operator's next action: the trial is invalid with the stop's reason, not scored
    from evo0_eval.scoring import Outcome

    with pytest.raises(Conflict, match="the robot was stopped during this trial: safety stop"):
        service.record(trial.id, Outcome(success=True))
    with store.session() as s:
        row = s.get(m.Trial, trial.id)
        assert row.status == m.INVALID and row.invalid_reason.startswith("the robot was stopped")
    nxt = service.current()
    with pytest.raises(Conflict, match="the robot is stopped"):
        service.start(nxt.id)
    assert svc_safety.resume(store, camp.id, "ann").reason == stop.reason
    service.start(nxt.id)
    assert np.array_equal(client.infer(droid_observation())["actions"], good())
    router.shutdown()
    with store.session() as s:
        rec = safety_reads.trial_counts(s, [camp.id])[trial.id]
    assert rec["chunks"] == 2 and rec["held"] == 1 and rec["violations"] == {"step": 1}
    assert peers["pi0"].calls + peers["evo0"].calls == script.sent


def test_an_estop_from_another_process_stops_the_router_at_its_next_call(rig, tmp_path):
    """The CLI, the console and the API record the stop in the store; the router (which
    only watches the store) holds from its next call on, without the policy server."""
    store, camp, _router, port, _peers, service, script = rig("clamp", [good()])
    trial = service.current()
    service.start(trial.id)
    client = robot(port)
    client.infer(droid_observation())
    from evo0_eval.store.schema.db import open_store

    other = open_store(str(tmp_path / "t.db"))  # another process's store: its own engine
    try:
        got = svc_safety.estop(other, camp.id, "gripper hit the table", "bob", "cli")
    finally:
        other.close()
    assert got.trial == trial.id and not got.already
    asked = script.sent
    assert np.allclose(client.infer(droid_observation())["actions"], good()[-1])
    assert script.sent == asked
    # a second stop while stopped records nothing new
    assert svc_safety.estop(store, camp.id, "again", "bob", "cli").already
    with store.session() as s:
        assert s.query(m.Event).filter_by(kind="estop").count() == 1


def test_an_estop_without_a_safety_block_still_forwards_nothing(campaign, peers, router):
    """No limits, so no last step to hold: the robot gets openpi's error frame instead."""
    store, camp = campaign
    service = OperatorService(store, camp.id, "ann", face="console")
    service.start(service.current().id)
    client = robot(router.port)
    client.infer(droid_observation())
    calls = sum(p.calls for p in peers.values())
    svc_safety.estop(store, camp.id, "cable caught", "ann", "cli")
    with pytest.raises(RuntimeError, match=r"the robot is stopped \(cable caught\)"):
        client.infer(droid_observation())
    assert sum(p.calls for p in peers.values()) == calls
