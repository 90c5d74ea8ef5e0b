"""examples/policy_server.py, as the README tells a user to run it: its own process on a free
loopback port, then a 2-trial sim campaign against it; the observation it was sent matches the
documented contract (keys, dtypes, shapes of the gripper embodiment)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from tests.conftest import REPO, cli, import_or_need
from tests.policies.test_remote_sim_e2e import trials

import_or_need("mujoco")
import_or_need("websockets")
pytestmark = [pytest.mark.sim, pytest.mark.slow]

PROTOCOL = """\
name: example-server
version: "1"
seed: 3
policies: {baseline: pi0, compare: [evo0]}
sim: {idle_stop_s: 0.2}
tasks:
  - {id: can_shelf, title: Can to shelf, instruction: put the can on the shelf, trials: 1,
     sim: {scene: can_shelf, time_limit_s: 3}}
"""


@pytest.fixture
def server():
    proc = subprocess.Popen(
        [
            sys.executable,
            str(REPO / "examples" / "policy_server.py"),
            "--port",
            "0",
            "--show",
            "--horizon",
            "4",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    try:
        first = proc.stdout.readline().strip()
        assert first.startswith("listening on ws://127.0.0.1:"), first + proc.stderr.read()
        yield proc, first.removeprefix("listening on ")
    finally:
        proc.kill()
        proc.communicate(timeout=30)  # reaps it and closes its pipes


def test_sim_campaign_against_the_example_server(tmp_path, server):
    from tests.backends.sim.conftest import rendering_problem

    proc, uri = server
    # without headless GL the client sends no images (image_keys=), the rest is the same
    uri = uri if rendering_problem() is None else f"{uri}#image_keys="
    proto = tmp_path / "p.yaml"
    proto.write_text(PROTOCOL)
    db = tmp_path / "t.db"
    res = cli(
        "run",
        str(proto),
        "--backend",
        "sim",
        "--db",
        str(db),
        "--policy",
        f"pi0={uri}",
        "--policy",
        f"evo0={uri}",
        timeout=300,
    )
    assert res.returncode == 0, res.stdout + res.stderr
    rows = trials(db)
    # played to the end (a hold-still policy fails the task), none invalid
    assert [(t.status, t.outcome.success) for t in rows] == [("done", False)] * 2
    assert {t.binding for t in rows} == {uri}
    proc.kill()
    out = proc.stdout.read()
    assert "observation/joint_position: float32 [4]" in out, out
    assert "observation/gripper_position: float32 [1]" in out
    assert "prompt: str" in out
    if "#image_keys=" not in uri:
        assert "observation/exterior_image_1_left: uint8 [224, 224, 3]" in out
        assert "observation/wrist_image_left: uint8 [224, 224, 3]" in out
