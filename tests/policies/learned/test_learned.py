"""Small sim-trained policies: demos on disk, a tiny retrain that must beat a mean predictor,
the shipped checkpoints (sha256, size, labels) and the `learned:` URIs."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from tests.conftest import import_or_need

import_or_need("torch", "the torch extra is not installed")
import_or_need("mujoco", "the sim extra is not installed")

pytestmark = [pytest.mark.sim]

TINY = """\
name: tiny-demos
version: "1"
seed: 5
policies: {baseline: pi0, compare: [evo0]}
tasks:
  - id: can_frontal
    title: can
    instruction: put the can on the coaster
    trials: 1
    score: {kind: binary}
    sim: {scene: can_frontal, time_limit_s: 0.15}
conditions:
  - {id: base, title: Base, sim: {disturbance: none}}
"""


@pytest.fixture(scope="module")
def tiny_demos(tmp_path_factory):
    """24 very short episodes at 32x32: only step 0 matters to a perceive-then-act model."""
    from evo0_eval.backends.sim.demos import record_demos
    from evo0_eval.protocol import load_protocol

    root = tmp_path_factory.mktemp("demos")
    (root / "p.yaml").write_text(TINY)
    protocol = load_protocol(root / "p.yaml").protocol
    summary = record_demos(protocol, root / "d", episodes=24, seed=3, image_size=(32, 32))
    return root / "d", summary


def test_demo_format(tiny_demos):
    directory, summary = tiny_demos
    meta = json.loads((directory / "meta.json").read_text())
    assert meta["format"] == "evo0-demos/1" and meta["episodes"] == summary.episodes == 24
    with np.load(directory / "episode_00000.npz") as z:
        t = len(z["state"])
        assert t >= 1 and z["base_rgb"].shape == (t, 32, 32, 3) and z["base_rgb"].dtype == np.uint8
        assert z["wrist_rgb"].shape == (t, 32, 32, 3)
        assert z["base_depth"].shape == (t, 32, 32) and 0.2 < float(z["base_depth"][0].min()) < 3
        assert z["action"].shape == (t, 5) and z["object_pos"].shape[1:] == (1, 3)
        assert int(z["seed"]) == 3 and int(z["initial_index"]) == 0 and z["labels"].shape == (7,)
        # the label is the true pose at step 0
        assert np.allclose(z["labels"][:2], z["object_pos"][0, 0, :2], atol=1e-3)


@pytest.mark.parametrize("kind", ["vision-2d", "vision-fused"])
def test_tiny_retrain_beats_the_mean_predictor(tiny_demos, tmp_path, kind):
    from evo0_eval.policies.learned.train import TrainConfig, train

    info = train(tiny_demos[0], tmp_path / "m.safetensors",
                 TrainConfig(kind=kind, steps=250, batch=16, holdout=0.0, channels=16, d=16))
    err, base = info["train"]["error_mm"], info["train"]["mean_predictor_error_mm"]
    varying = [0, 1, 4, 5]  # pick x, y and place x, y (heights are fixed in the base condition)
    assert sum(err[i] for i in varying) < 0.7 * sum(base[i] for i in varying), (err, base)
    assert info["sha256"] and info["size_bytes"] < 10_000_000


def test_learned_uri_refuses_a_tampered_checkpoint(tiny_demos, tmp_path):
    from evo0_eval.errors import UserError
    from evo0_eval.policies.learned.train import TrainConfig, train
    from evo0_eval.policies.registry import make_policy

    path = tmp_path / "m.safetensors"
    train(tiny_demos[0], path, TrainConfig(steps=2, channels=8, d=8))
    policy = make_policy(f"learned:{path}")
    assert not policy.is_test_double and policy.needs_images
    path.write_bytes(path.read_bytes() + b"x")
    with pytest.raises(UserError, match="does not match the sha256"):
        make_policy(f"learned:{path}")
    with pytest.raises(UserError, match="did you mean 'vision-2d'"):
        make_policy("learned:vision-2")


@pytest.mark.parametrize("name", ["vision-2d", "vision-fused"])
def test_shipped_checkpoints(name):
    from evo0_eval.policies.learned.policy import CHECKPOINTS
    from evo0_eval.policies.learned.train import sha256

    path = CHECKPOINTS / f"{name}.safetensors"
    info = json.loads(path.with_suffix(".json").read_text())
    assert info["sha256"] == sha256(path) and path.stat().st_size < 10_000_000
    assert info["kind"] == name and "not Evo-0" in info["label"]
    assert info["data"]["condition"] == "base" and info["data"]["seed"] is not None
    err, base = info["train"]["error_mm"], info["train"]["mean_predictor_error_mm"]
    assert err[0] < base[0] and err[4] < base[4]


def test_learned_policy_perceives_once_and_acts(tiny_demos, tmp_path):
    from evo0_eval.policies.base import Observation
    from evo0_eval.policies.learned.train import TrainConfig, train
    from evo0_eval.policies.registry import make_policy

    path = tmp_path / "f.safetensors"
    train(tiny_demos[0], path, TrainConfig(kind="vision-fused", steps=2, channels=8, d=8))
    shutil.copy(path.with_suffix(".json"), tmp_path / "copy.json")
    policy = make_policy(f"learned:{path}")
    assert policy.depth_cameras == ("base",)
    with np.load(tiny_demos[0] / "episode_00000.npz") as z:
        obs = Observation({"base": z["base_rgb"][0], "base_depth": z["base_depth"][0]},
                          z["state"][0], "put the can on the coaster")
    policy.reset("can_frontal", obs.instruction)
    action = policy.act(obs)
    assert action.shape == (5,) and np.all(np.isfinite(action)) and not policy.needs_images
    policy.reset("can_frontal", obs.instruction)
    assert policy.needs_images


def test_labels_name_every_binding():
    from evo0_eval.report.tables.build import policy_labels
    from evo0_eval.store.counts import CellCounts

    def cell(policy, *bindings):
        return CellCounts(1, "t", None, None, policy, bindings=frozenset(bindings))

    counts = {("t", None, None, "evo0"): cell("evo0", "learned:vision-fused"),
              ("t", None, None, "pi0"): cell("pi0", "ws://h:8000#key=x"),
              ("t", None, None, "x"): cell("x")}
    labels = policy_labels(("evo0", "pi0", "x"), counts)
    assert labels == {"evo0": "evo0 ← learned:vision-fused (sim-trained, not Evo-0)",
                      "pi0": "pi0 ← ws://h:8000", "x": "x"}
