"""Fixtures: a two-policy campaign, two openpi peers, a router in this process, and an
operator session whose stdin plays the robot at each rollout prompt."""

from __future__ import annotations

import io

import pytest

from tests.conftest import import_or_need, write

import_or_need(
    "openpi_client.websocket_client_policy",
    "the router's tests need openpi-client (scripts/install.sh installs it with --no-deps)",
)

ROUTED = """\
name: routed
version: 1
seed: 11
policies: {baseline: pi0, compare: [evo0]}
blinding: true
failure_tags: [no_grasp]
tasks:
  - id: pick
    title: Pick the can
    instruction: pick up the can
    trials: 2
  - id: place
    title: Place the can
    instruction: put the can on the plate
    trials: 1
"""
VALUES = {"pi0": 1.0, "evo0": 2.0}


@pytest.fixture
def campaign(tmp_path):
    from evo0_eval.campaign import open_campaign
    from evo0_eval.protocol import load_protocol
    from evo0_eval.store.schema.db import open_store

    store = open_store(str(tmp_path / "t.db"))
    camp = open_campaign(
        store, load_protocol(write(tmp_path / "routed.yaml", ROUTED)), operator="ann"
    )
    yield store, camp
    store.close()


@pytest.fixture
def peers():
    from tests.router.peers import OpenpiPeer

    made = {pid: OpenpiPeer(pid, value) for pid, value in VALUES.items()}
    yield made
    for peer in made.values():
        peer.kill()


@pytest.fixture
def router(campaign, peers):
    from evo0_eval.router.server import Router

    store, camp = campaign
    bindings = {pid: f"{p.uri}#retries=1&backoff_s=0&timeout_s=20" for pid, p in peers.items()}
    r = Router(store, camp.id, bindings, flush_every=2)
    r.port = r.start()
    yield r
    r.shutdown()


class RobotAtPrompts(io.StringIO):
    """stdin for the operator session that answers by the prompt it was just shown (so the
    test does not depend on how many questions a trial asks): at the rollout prompt it first
    runs `rollout()` — the robot acting while the operator watches — then presses Enter."""

    def __init__(self, out: io.StringIO, rollout, answers: dict[str, str] | None = None):
        super().__init__()
        self.out, self.rollout = out, rollout
        self.answers = {"rollout finished": "", "success?": "y", **(answers or {})}
        self.seen = 0

    def readline(self, *_args) -> str:
        shown = self.out.getvalue()[self.seen :]
        self.seen = len(self.out.getvalue())
        prompt = shown.rstrip().splitlines()[-1] if shown.strip() else ""
        for key, answer in self.answers.items():
            if key in prompt:
                if key == "rollout finished":
                    answer = self.rollout() or answer
                return answer + "\n"
        return "\n"
