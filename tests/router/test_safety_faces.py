"""The stop and the resume through the operator's terminal and `evo0-eval estop`: a safety
stop mid-rollout is marked invalid at the next prompt with the stop's reason, the next trial
waits for `resume`, and the CLI stops a router running beside it (a real openpi client)."""

from __future__ import annotations

import io

import numpy as np
import pytest

from evo0_eval.backends.operator import OperatorBackend
from evo0_eval.backends.terminal import Terminal
from evo0_eval.campaign import run_campaign
from evo0_eval.store.reads import safety as safety_reads
from evo0_eval.store.schema import models as m
from tests.conftest import cli
from tests.router.conftest import RobotAtPrompts
from tests.router.peers import droid_observation
from tests.router.test_safety_router import BAD, good, robot, setup


def test_a_safety_stop_mid_rollout_is_invalid_at_the_next_prompt_and_waits_for_resume(tmp_path):
    store, camp, router, port, peers, _svc, _script = setup(
        tmp_path, "stop", [good(), BAD["range"](), good()]
    )
    client = robot(port)
    rollouts: list[np.ndarray] = []

    def rollout():
        if len(rollouts) >= 3:
            return "quit"  # the trial after the resumed one: stop the session there
        for _ in range(2):
            rollouts.append(client.infer(droid_observation())["actions"])
        return None

    out = io.StringIO()
    answers = {"type resume": "resume"}
    term = Terminal(RobotAtPrompts(out, rollout, answers), out, io.StringIO(), interactive=False)
    try:
        with store.session() as s:
            first = min(t.id for t in s.query(m.Trial).filter_by(campaign_id=camp.id))
        run_campaign(store, camp, OperatorBackend("ann", term=term))
    finally:
        router.shutdown()
        for p in peers.values():
            p.kill()
    text = out.getvalue()
    reason = "safety stop: an action out of range (dimension 0, row 3)"
    assert f"the robot was stopped during this trial: {reason}" in text
    assert f"The robot is stopped: {reason} (router)." in text
    assert "Resumed; the router forwards actions again." in text
    assert np.allclose(rollouts[1], good()[-1])  # the stop: a hold, not the bad chunk
    assert np.array_equal(rollouts[2], good())  # resumed, a new trial: forwarded again
    with store.session() as s:
        row = s.get(m.Trial, first)
        assert row.status == m.INVALID and row.invalid_reason.endswith(reason)
        assert safety_reads.stop_in_force(s, camp.id) is None
    store.close()


def test_estop_cli_stops_resumes_and_says_so_in_one_line(tmp_path):
    store, camp, router, port, peers, service, script = setup(tmp_path, "clamp", [good()])
    db = str(tmp_path / "t.db")
    try:
        trial = service.current()
        service.start(trial.id)
        client = robot(port)
        client.infer(droid_observation())
        r = cli(*["estop", "--campaign", str(camp.id), "--reason", "cable caught", "--db", db])
        assert r.returncode == 0, r.stderr
        assert "robot stopped (cable caught)" in r.stdout
        assert f"trial {trial.id} is marked invalid at the operator's next step" in r.stdout
        asked = script.sent
        assert np.allclose(client.infer(droid_observation())["actions"], good()[-1])
        assert script.sent == asked  # nothing forwarded
        r = cli(*["estop", "--campaign", str(camp.id), "--status", "--db", db])
        assert "the robot is stopped since" in r.stdout and "(cli): cable caught" in r.stdout
        r = cli(*["estop", "--campaign", str(camp.id), "--resume", "--db", db])
        assert "resumed (the stop was: cable caught)" in r.stdout
        r = cli(*["estop", "--campaign", str(camp.id), "--db", db])
        assert r.returncode != 0 and "give exactly one of --reason TEXT" in r.stderr
        assert "Traceback" not in r.stderr
        r = cli(*["estop", "--campaign", "99", "--reason", "x", "--db", db])
        assert r.returncode != 0 and "no campaign 99" in r.stderr
    finally:
        router.shutdown()
        for p in peers.values():
            p.kill()
        store.close()


@pytest.mark.parametrize("reason", ["   ", "a\x00b"])
def test_a_stop_without_a_storable_reason_is_one_line_and_writes_nothing(tmp_path, reason):
    store, camp, router, _port, peers, _svc, _ = setup(tmp_path, "clamp", [good()])
    router.shutdown()
    for p in peers.values():
        p.kill()
    r = cli(
        *["estop", "--campaign", str(camp.id), "--reason", reason, "--db", str(tmp_path / "t.db")]
    )
    assert (
        r.returncode != 0
        and "Traceback" not in r.stderr
        and len(r.stderr.strip().splitlines()) == 1
    )
    with store.session() as s:
        assert safety_reads.stop_in_force(s, camp.id) is None
    store.close()
