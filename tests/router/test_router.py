"""The policy router end to end: two real openpi peers, a real openpi-client robot loop over
loopback, the operator session starting and scoring each trial."""

from __future__ import annotations

import io

import numpy as np
import pytest

from evo0_eval.backends.operator import OperatorBackend
from evo0_eval.backends.terminal import Terminal
from evo0_eval.campaign import run_campaign
from evo0_eval.store.reads import route_events
from evo0_eval.store.schema import models as m
from evo0_eval.store.writes import lookups, rollouts
from tests.router.conftest import VALUES, RobotAtPrompts
from tests.router.peers import droid_observation

CALLS = 3


def _client(router):
    from openpi_client.websocket_client_policy import WebsocketClientPolicy

    return WebsocketClientPolicy(host="127.0.0.1", port=router.port)


def _running(store, campaign_id):
    with store.session() as s:
        trial = rollouts.current_trial(s, campaign_id)
        return (trial.id, trial.policy) if trial else None


def test_every_trial_gets_its_scheduled_policy_and_the_robot_never_learns_which(
    campaign, peers, router
):
    store, camp = campaign
    robot = _client(router)
    meta = robot.get_server_metadata()
    assert meta == {"server": "evo0-eval-router", "campaign": camp.id}
    with pytest.raises(RuntimeError, match="no trial is running"):
        robot.infer(droid_observation())
    seen: list[tuple[int, str, float]] = []

    def rollout():
        trial_id, policy = _running(store, camp.id)
        for i in range(CALLS):
            actions = robot.infer(droid_observation(i))["actions"]
            assert actions.shape == (10, 8)
            seen.append((trial_id, policy, float(np.unique(actions).item())))

    out = io.StringIO()
    term = Terminal(RobotAtPrompts(out, rollout), out, io.StringIO(), interactive=False)
    result = run_campaign(store, camp, OperatorBackend("ann", term=term))
    assert result.status == "finished" and result.done == 6
    assert [v for _, policy, v in seen] == [VALUES[policy] for _, policy, _ in seen]
    assert {policy for _, policy, _ in seen} == {"pi0", "evo0"}
    with pytest.raises(RuntimeError, match="no trial is running"):
        robot.infer(droid_observation())
    robot._ws.close()
    router.shutdown()
    text = out.getvalue()
    assert "pi0" not in text and "evo0" not in text and "127.0.0.1" not in text
    with store.session() as s:
        stats = route_events.route_stats(s, camp.id)
        trials = lookups.pending_trials(s, camp.id)
    assert not trials
    assert sorted(stats) == sorted({t for t, _, _ in seen})
    for rec in stats.values():
        assert rec["calls"] == CALLS and rec["faults"] == 0
        assert 0 < rec["p50_ms"] <= rec["p95_ms"]
    assert sum(p.calls for p in peers.values()) == 6 * CALLS


def test_a_killed_server_marks_the_trial_invalid_at_the_next_prompt(campaign, peers, router):
    store, camp = campaign
    robot = _client(router)
    errors: list[str] = []

    def rollout():
        if errors:
            return "quit"  # the next trial's rollout prompt: stop the session there
        _, policy = _running(store, camp.id)
        peers[policy].kill()
        for _ in range(2):
            try:
                robot.infer(droid_observation())
            except RuntimeError as exc:
                errors.append(str(exc))
        return None

    out = io.StringIO()
    term = Terminal(RobotAtPrompts(out, rollout), out, io.StringIO(), interactive=False)
    with store.session() as s:
        first = lookups.next_pending(s, camp.id)
    run_campaign(store, camp, OperatorBackend("ann", term=term))
    assert "the policy server failed during trial" in errors[0]
    assert "already failed" in errors[1]
    with store.session() as s:
        trial = s.get(m.Trial, first.id)
        fault = route_events.route_fault(s, camp.id, first.id)
        assert trial.status == m.INVALID and trial.outcome is None
        assert trial.invalid_reason == f"the policy server failed during this trial: {fault}"
        assert lookups.count_status(s, camp.id, m.INVALID) == 1
    assert "dropped the connection" in fault or "cannot reach" in fault
    for text in (fault, out.getvalue().replace("evo0-eval", ""), *errors):
        assert "127.0.0.1" not in text and "pi0" not in text and "evo0" not in text
    assert f"the policy server failed during this trial: {fault}" in out.getvalue()
