"""A level's `instruction:` reaches the policy as openpi's `prompt`: a real openpi-client robot
loop sends its own prompt, the router replaces it with the running cell's instruction (the
task's own in the base cells), and the operator is shown the words without the policy."""

from __future__ import annotations

import io

import numpy as np
import pytest

from evo0_eval.backends.operator import OperatorBackend
from evo0_eval.backends.terminal import Terminal
from evo0_eval.campaign import run_campaign
from evo0_eval.store.writes import lookups, rollouts
from tests.conftest import write
from tests.router.conftest import RobotAtPrompts
from tests.router.peers import DIM, HORIZON, OpenpiPeer, droid_observation

WORDED = """\
name: worded
version: 1
seed: 5
policies: {baseline: pi0, compare: [evo0]}
tasks:
  - {id: pick, title: Pick the can, instruction: pick up the can, trials: 1}
conditions:
  - {id: base, title: Base}
  - id: language
    title: Instruction variation
    levels:
      - {id: paraphrase, title: Paraphrase, instruction: grab the tin}
      - {id: distractor, title: Distractor words, instruction: "{instruction}, not the bottle"}
"""
EXPECTED = {
    ("base", "base"): "pick up the can",
    ("language", "paraphrase"): "grab the tin",
    ("language", "distractor"): "pick up the can, not the bottle",
}


class PromptPeer(OpenpiPeer):
    """An openpi server that remembers the prompt of every observation it was sent."""

    def __init__(self, name: str):
        from openpi_client import msgpack_numpy

        self.prompts: list[str] = []

        def reply(obs: dict) -> bytes:
            self.prompts.append(obs["prompt"])
            assert obs["observation/joint_position"].shape == (7,)  # arrays arrive intact
            return msgpack_numpy.packb({"actions": np.zeros((HORIZON, DIM), np.float32)})

        super().__init__(name, 0.0, reply=reply)


@pytest.fixture
def worded(tmp_path):
    from evo0_eval.campaign import open_campaign
    from evo0_eval.protocol import load_protocol
    from evo0_eval.router.server import Router
    from evo0_eval.store.schema.db import open_store

    store = open_store(str(tmp_path / "t.db"))
    camp = open_campaign(store, load_protocol(write(tmp_path / "w.yaml", WORDED)), operator="ann")
    peers = {pid: PromptPeer(pid) for pid in ("pi0", "evo0")}
    router = Router(store, camp.id, {pid: p.uri for pid, p in peers.items()})
    router.port = router.start()
    yield store, camp, peers, router
    router.shutdown()
    for p in peers.values():
        p.kill()
    store.close()


def test_each_trial_gets_its_cells_instruction_as_the_prompt(worded):
    from openpi_client.websocket_client_policy import WebsocketClientPolicy

    store, camp, peers, router = worded
    robot = WebsocketClientPolicy(host="127.0.0.1", port=router.port)
    sent: list[tuple[str, str]] = []

    def rollout():
        with store.session() as s:
            trial = rollouts.current_trial(s, camp.id)
            cell, policy = (trial.condition, trial.level), trial.policy
        before = len(peers[policy].prompts)
        robot.infer(droid_observation(len(sent)))  # the robot says "pick up the can"
        assert len(peers[policy].prompts) == before + 1
        sent.append((EXPECTED[cell], peers[policy].prompts[-1]))

    out = io.StringIO()
    term = Terminal(RobotAtPrompts(out, rollout), out, io.StringIO(), interactive=False)
    result = run_campaign(store, camp, OperatorBackend("ann", term=term))
    assert result.status == "finished" and len(sent) == 6
    assert all(want == got for want, got in sent), sent
    text = out.getvalue()
    assert "Instruction: grab the tin (this condition's instruction; the task's: pick up " in text
    assert "Instruction: pick up the can, not the bottle (this condition's" in text
    assert "pi0" not in text and "evo0" not in text
    robot._ws.close()


def test_a_protocol_without_instruction_levels_forwards_frames_unchanged(campaign, peers, router):
    from evo0_eval.router.prompt import Prompts

    store, camp = campaign
    assert router.prompts.active is False
    with store.session() as s:
        protocol = lookups.campaign_protocol(lookups.get_campaign(s, camp.id))
    assert Prompts(protocol).of("pick", None, None) is None


def test_with_prompt_replaces_or_adds_the_prompt_and_keeps_the_arrays():
    from evo0_eval.policies import wire
    from evo0_eval.router.prompt import with_prompt

    obs = droid_observation(3)
    for frame in (wire.packb(obs), wire.packb({k: v for k, v in obs.items() if k != "prompt"})):
        back = wire.unpackb(with_prompt(frame, "grab the tin"))
        assert back["prompt"] == "grab the tin"
        for key, value in obs.items():
            if key != "prompt":
                np.testing.assert_array_equal(back[key], value)
                assert back[key].dtype == value.dtype
