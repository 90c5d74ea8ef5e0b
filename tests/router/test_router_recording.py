"""The router records each trial's episode between a real openpi client and the policy
servers: the robot's images and state, the actions it got, the trial's identity and never
the policy while blinded; the next trial closes the previous one's episode."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from tests.conftest import import_or_need
from tests.router.conftest import VALUES

import_or_need("av", "PyAV is the dataset extra's (pip install -e '.[dataset]')")

CAMERAS = ("exterior_image_1_left", "wrist_image_left")


@pytest.fixture
def recording_router(campaign, peers, tmp_path):
    from evo0_eval.episodes import RecordSettings
    from evo0_eval.router.server import Router

    store, camp = campaign
    bindings = {pid: f"{p.uri}#retries=1&backoff_s=0&timeout_s=20" for pid, p in peers.items()}
    settings = RecordSettings(CAMERAS, 5, str(tmp_path / "eps"))
    r = Router(store, camp.id, bindings, flush_every=2, record=settings)
    r.port = r.start()
    yield r
    r.shutdown()


def _obs(i: int) -> dict:
    img = np.full((64, 96, 3), 10 * i, np.uint8)
    return {
        "observation/exterior_image_1_left": img,
        "observation/wrist_image_left": 255 - img,
        "observation/joint_position": np.arange(7, dtype=np.float32) + i,
        "observation/gripper_position": np.zeros(1, np.float32),
        "prompt": "pick up the can",
    }


def test_router_keeps_each_trials_episode_blinded(recording_router, campaign, tmp_path):
    from openpi_client.websocket_client_policy import WebsocketClientPolicy

    from evo0_eval.episodes import episode_dir, read_episode
    from evo0_eval.store.writes import lookups, rollouts

    store, camp = campaign
    warnings.filterwarnings("ignore", category=DeprecationWarning)
    trials = []
    with store.session() as s:
        for _ in range(2):
            t = lookups.next_pending(s, camp.id)
            rollouts.start_trial(s, t, "ann")
            trials.append((t.id, t.seq, t.code, t.policy))
            client = WebsocketClientPolicy(host="127.0.0.1", port=recording_router.port)
            for i in range(4):
                client.infer(_obs(i))
            t.status, t.outcome_id = "invalid", None  # move on: the next trial runs
            s.commit()
    recording_router.shutdown()
    for tid, seq, code, policy in trials:
        ep = read_episode(episode_dir(tmp_path / "eps", camp.id, seq, code))
        assert ep is not None, (tid, seq, code)
        assert ep.meta["trial"] == tid and ep.meta["source"] == "router"
        assert "policy" not in ep.meta  # blinded: the file never names it
        assert len(ep.timestamp) == 4 and ep.meta["cameras"].keys() == set(CAMERAS)
        assert ep.state[2].tolist() == [0, 2, 3, 4, 5, 6, 7, 8]  # gripper, then joints (key order)
        assert np.allclose(ep.action, VALUES[policy])  # what the robot got from its server
        assert policy not in {str(v) for v in ep.meta.values()}
