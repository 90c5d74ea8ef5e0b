"""The router hides the arm (issue 26, item 5): the robot gets only `actions` (one dtype,
no server keys or timings), fault reasons are the same words whichever policy failed and
whatever its options (the server's own text only in the detail), and a blinded `route
--stats` shows totals, per trial (with the detail) only once the campaign is revealed."""

from __future__ import annotations

import socket

import numpy as np

from evo0_eval.store.reads import route_events
from evo0_eval.store.writes import invalidation, lookups, rollouts
from tests.router.peers import OpenpiPeer, droid_observation


def _pack(obj) -> bytes:
    from openpi_client import msgpack_numpy

    return msgpack_numpy.packb(obj)


def _telling(name: str, dtype):
    """A server whose reply says who it is, as real ones do (model, host, timings)."""

    def reply(obs):
        return _pack(
            {
                "actions": np.full((10, 8), 1.0, dtype),
                "model": f"{name}-secret",
                "server_timing": {"infer_ms": 40.0, "host": f"gpu-{name}"},
                "policy_timing": {"infer_ms": 39.0},
                "state": np.zeros(8),
            }
        )

    return reply


def _route_one(store, camp, bindings: dict[str, str], policy: str):
    """Start the next pending trial of `policy`, make one robot call through a router with
    `bindings`; (the trial, the reply or the RuntimeError the robot's client raised)."""
    from openpi_client.websocket_client_policy import WebsocketClientPolicy

    from evo0_eval.router.server import Router

    router = Router(store, camp.id, bindings)
    port = router.start()
    try:
        with store.session() as s:
            trial = next(t for t in lookups.pending_trials(s, camp.id) if t.policy == policy)
            rollouts.start_trial(s, trial, "ann")
        robot = WebsocketClientPolicy(host="127.0.0.1", port=port)
        try:
            got = robot.infer(droid_observation())
        except RuntimeError as exc:
            got = exc
        robot._ws.close()
    finally:
        router.shutdown()
    with store.session() as s:
        invalidation.invalidate(s, lookups.get_trial(s, trial.id), "test: next trial", "ann")
    return trial, got


def test_the_robot_gets_only_the_actions_in_one_dtype(campaign):
    store, camp = campaign
    peers = {
        "pi0": OpenpiPeer("pi0", 1.0, reply=_telling("pi0", np.float64)),
        "evo0": OpenpiPeer("evo0", 2.0, reply=_telling("evo0", np.float32)),
    }
    try:
        bindings = {pid: p.uri for pid, p in peers.items()}
        replies = {pid: _route_one(store, camp, bindings, pid)[1] for pid in peers}
    finally:
        for p in peers.values():
            p.kill()
    for reply in replies.values():
        assert set(reply) == {"actions"}, reply.keys()
        assert reply["actions"].dtype == np.float32 and reply["actions"].shape == (10, 8)
    assert replies["pi0"]["actions"].tobytes() == replies["evo0"]["actions"].tobytes()


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _big(obs):
    return _pack({"actions": np.zeros((400, 1000))})  # 3.2 MB: over either max_frame_mb


def test_fault_reasons_carry_neither_options_nor_the_servers_words(campaign):
    store, camp = campaign
    big = {"pi0": OpenpiPeer("pi0", 1.0, reply=_big), "evo0": OpenpiPeer("evo0", 2.0, reply=_big)}
    loading = OpenpiPeer(
        "pi0",
        1.0,
        reply=lambda obs: (
            "Traceback (most recent call last):\nRuntimeError: pi0-secret is loading ..."
        ),
    )
    try:
        over = {
            pid: f"{p.uri}#max_frame_mb={n}&retries=1"
            for (pid, p), n in zip(big.items(), (1, 2), strict=True)
        }
        faults = {pid: _route_one(store, camp, over, pid) for pid in big}
        gone = {
            pid: f"ws://127.0.0.1:{_closed_port()}#retries={i + 1}&backoff_s=0"
            for i, pid in enumerate(big)
        }
        faults.update({f"{pid}-gone": _route_one(store, camp, gone, pid) for pid in big})
        said = _route_one(store, camp, {"pi0": loading.uri, "evo0": loading.uri}, "pi0")
    finally:
        for p in (*big.values(), loading):
            p.kill()
    with store.session() as s:
        reason = {k: route_events.route_fault(s, camp.id, t.id) for k, (t, _) in faults.items()}
        said_rec = route_events.route_stats(s, camp.id)[said[0].id]
    assert reason["pi0"] == reason["evo0"] == "the policy server sent an invalid reply"
    assert reason["pi0-gone"] == reason["evo0-gone"] == "cannot reach the policy server"
    for k, (trial, robot_error) in faults.items():  # the robot reads the same words
        assert str(robot_error).endswith(
            f"failed during trial {trial.id}: {reason[k]}; the operator session marks it invalid"
        )
    assert said_rec["fault"] == "the policy server reported an error"
    assert "pi0-secret" not in str(said[1])
    assert said_rec["detail"].endswith("RuntimeError: pi0-secret is loading ...")
    assert said_rec["detail"].startswith("Traceback")  # the full text, for after unblinding


def test_a_blinded_stats_shows_totals_and_per_trial_only_once_revealed(campaign, tmp_path, capsys):
    from evo0_eval.cli.route_cmds import route
    from evo0_eval.store.reads.blinding_rows import record_unblind

    store, camp = campaign
    with store.session() as s:
        by_policy = {t.policy: t for t in lookups.pending_trials(s, camp.id)}
        for policy, (p50, mean) in {"pi0": (9.5, 10.0), "evo0": (48.5, 50.0)}.items():
            trial = by_policy[policy]
            rollouts.record_route(
                s,
                camp.id,
                trial.id,
                {
                    "trial": trial.id,
                    "calls": 10,
                    "faults": 0,
                    "p50_ms": p50,
                    "p95_ms": p50 + 1,
                    "mean_ms": mean,
                },
            )
        rollouts.record_route(
            s,
            camp.id,
            by_policy["pi0"].id,
            {
                "trial": by_policy["pi0"].id,
                "calls": 10,
                "faults": 1,
                "p50_ms": 9.5,
                "p95_ms": 10.5,
                "mean_ms": 10.0,
                "fault": "the policy server reported an error",
                "detail": "RuntimeError: pi0-secret is loading ...",
            },
        )
    route(campaign=camp.id, db=str(tmp_path / "t.db"), stats=True)
    out = capsys.readouterr().out
    assert "blinded and unfinished: totals only" in out
    assert out.splitlines()[-1].split() == ["2", "20", "30.00", "1"]
    shown = out.replace("evo0-eval", "")  # the tool's own name
    for hidden in ("9.50", "48.50", "pi0", "evo0", "secret", "reported"):
        assert hidden not in shown, hidden
    with store.session() as s:
        record_unblind(s, lookups.get_campaign(s, camp.id), "ann", "test")
    route(campaign=camp.id, db=str(tmp_path / "t.db"), stats=True)
    out = capsys.readouterr().out
    rows = {ln.split()[0]: ln.split() for ln in out.splitlines()[1:] if ln.split()[0].isdigit()}
    assert rows[str(by_policy["pi0"].id)][:7] == [
        str(by_policy["pi0"].id),
        "10",
        "9.50",
        "10.50",
        "-",  # the record has no duration_s (the router's since issue 24 §4)
        "1",
        "pi0",
    ]
    assert rows[str(by_policy["evo0"].id)][6] == "evo0"
    assert "| RuntimeError: pi0-secret is loading ..." in out
