"""Each way a policy server can let a routed trial down is stored as a blinded fault reason
(the server's own text only as `detail`), and the bindings/CLI mistakes are one line."""

from __future__ import annotations

import numpy as np
import pytest

from evo0_eval.errors import UserError
from evo0_eval.store.reads import route_events
from evo0_eval.store.writes import lookups, rollouts
from tests.conftest import cli as run_cli
from tests.router.peers import OpenpiPeer, droid_observation


def _pack(obj) -> bytes:
    from openpi_client import msgpack_numpy

    return msgpack_numpy.packb(obj)


FAULTS = {
    "garbage": (lambda obs: b"\xc1\xc1 not msgpack", "malformed a reply"),
    "error": (
        lambda obs: "Traceback ...\nValueError: pi0_fast_droid checkpoint missing",
        "the policy server reported an error",
    ),
    "no-actions": (lambda obs: _pack({"act": np.zeros((2, 2))}), "reply has no 'actions'"),
    "nan": (lambda obs: _pack({"actions": np.full((4, 8), np.nan)}), "NaN or inf"),
    "oversize": (lambda obs: _pack({"actions": np.zeros((400, 1000))}), "over max_frame_mb=1"),
}


@pytest.mark.parametrize("mode", sorted(FAULTS))
def test_a_faulty_reply_is_a_blinded_fault_of_that_trial(campaign, mode):
    from openpi_client.websocket_client_policy import WebsocketClientPolicy

    from evo0_eval.router.server import Router

    store, camp = campaign
    reply, expected = FAULTS[mode]
    bad = OpenpiPeer("evo0", 2.0, reply=reply)
    good = OpenpiPeer("pi0", 1.0)
    router = Router(
        store, camp.id, {"pi0": good.uri, "evo0": f"{bad.uri}#max_frame_mb=1&retries=1"}
    )
    port = router.start()
    try:
        with store.session() as s:
            trial = next(t for t in lookups.pending_trials(s, camp.id) if t.policy == "evo0")
            rollouts.start_trial(s, trial, "ann")
        robot = WebsocketClientPolicy(host="127.0.0.1", port=port)
        with pytest.raises(RuntimeError, match=f"failed during trial {trial.id}"):
            robot.infer(droid_observation())
        robot._ws.close()
    finally:
        router.shutdown()
        bad.kill()
        good.kill()
    with store.session() as s:
        fault = route_events.route_fault(s, camp.id, trial.id)
        rec = route_events.route_stats(s, camp.id)[trial.id]
    assert fault == (
        "the policy server reported an error"
        if mode == "error"
        else "the policy server sent an invalid reply"
    )  # the same for every arm
    assert expected in rec["detail"] or mode == "error"  # the full text, for after unblinding
    assert rec["faults"] == 1 and rec["calls"] == 0
    assert "127.0.0.1" not in fault and str(bad.port) not in fault and "pi0" not in fault
    if mode == "error":
        assert rec["detail"].endswith("ValueError: pi0_fast_droid checkpoint missing")


def test_bindings_must_cover_exactly_the_campaigns_policies(campaign):
    from evo0_eval.router.server import Router

    store, camp = campaign
    with pytest.raises(UserError, match="no server for evo0"):
        Router(store, camp.id, {"pi0": "ws://h:1"})
    with pytest.raises(UserError, match=r"no policy 'evo1' \(did you mean 'evo0'\?\)"):
        Router(store, camp.id, {"pi0": "ws://h:1", "evo1": "ws://h:2"})
    with pytest.raises(UserError, match="must look like ws://HOST:PORT"):
        Router(store, camp.id, {"pi0": "http://h:1", "evo0": "ws://h:2"})


@pytest.mark.slow
def test_route_cli_mistakes_are_one_line_and_stats_print(campaign, tmp_path):
    store, camp = campaign
    db = str(tmp_path / "t.db")
    res = run_cli("route", "--campaign", str(camp.id), "--db", db, "--policy", "pi0=ws://h:1")
    assert res.returncode == 1 and res.stderr.strip().splitlines() == [
        "evo0-eval: error: --policy: no server for evo0: every policy of the campaign needs "
        "--policy ID=ws://HOST:PORT"
    ]
    res = run_cli("route", "--campaign", str(camp.id), "--db", db, "--listen", "nowhere")
    assert res.returncode == 1 and "--listen: 'nowhere' must look like HOST:PORT" in res.stderr
    with store.session() as s:
        trial = lookups.next_pending(s, camp.id)
        rollouts.record_route(
            s,
            camp.id,
            trial.id,
            {"trial": trial.id, "calls": 4, "faults": 0, "p50_ms": 1.5, "p95_ms": 2.25},
        )
    res = run_cli("route", "--campaign", str(camp.id), "--db", db, "--stats")
    assert res.returncode == 0, res.stderr
    assert res.stdout.splitlines()[-1].split() == ["1", "4", "1.50", "0"]  # blinded: totals


@pytest.mark.slow
def test_the_route_command_serves_until_ctrl_c(campaign, peers, tmp_path):
    import os
    import re
    import signal
    import subprocess
    import sys

    from openpi_client.websocket_client_policy import WebsocketClientPolicy

    store, camp = campaign
    args = [
        sys.executable,
        "-m",
        "evo0_eval",
        "route",
        "--campaign",
        str(camp.id),
        "--db",
        str(tmp_path / "t.db"),
        "--listen",
        "127.0.0.1:0",
        *(f"--policy={pid}={p.uri}" for pid, p in peers.items()),
    ]
    proc = subprocess.Popen(
        args,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        first = proc.stdout.readline()
        port = int(re.search(r"ws://127\.0\.0\.1:(\d+)", first).group(1))
        assert "pi0" not in first and "evo0" not in first
        robot = WebsocketClientPolicy(host="127.0.0.1", port=port)
        assert robot.get_server_metadata()["server"] == "evo0-eval-router"
        with store.session() as s:
            trial = lookups.next_pending(s, camp.id)
            rollouts.start_trial(s, trial, "ann")
        actions = robot.infer(droid_observation())["actions"]
        assert float(np.unique(actions).item()) == {"pi0": 1.0, "evo0": 2.0}[trial.policy]
        robot._ws.close()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert "Router stopped" in out
    with store.session() as s:
        assert route_events.route_stats(s, camp.id)[trial.id]["calls"] == 1
