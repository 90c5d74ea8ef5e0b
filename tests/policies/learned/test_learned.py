"""Small sim-trained policies: demos on disk, a tiny retrain that must beat a mean predictor,
the shipped checkpoints (sha256, size, labels) and the `learned:` URIs."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from tests.conftest import installed_or_need

installed_or_need("torch", "the torch extra is not installed")
installed_or_need("mujoco", "the sim extra is not installed")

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


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["vision-2d", "vision-fused"])
def test_tiny_retrain_beats_the_mean_predictor(tiny_demos, tmp_path, kind):
    from evo0_eval.policies.learned.train import TrainConfig, train

    info = train(
        tiny_demos[0],
        tmp_path / "m.safetensors",
        TrainConfig(kind=kind, steps=250, batch=16, holdout=0.0, channels=16, d=16),
    )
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


SNAPSHOTS = {"vision-fused@900": 0.6, "vision-fused@1200": 0.8, "vision-fused@1380": 0.92}


@pytest.mark.parametrize("name", ["vision-2d", "vision-fused", *SNAPSHOTS])
def test_shipped_checkpoints(name):
    from evo0_eval.policies.learned.policy import CHECKPOINTS, checkpoint_path
    from evo0_eval.policies.learned.train import sha256

    path = checkpoint_path(f"learned:{name}#replan_steps=15")
    assert path == CHECKPOINTS / f"{name}.safetensors"
    info = json.loads(path.with_suffix(".json").read_text())
    assert info["sha256"] == sha256(path) and path.stat().st_size < 1_000_000
    assert info["kind"] == name.split("@")[0] and "not Evo-0" in info["label"]
    step = info["checkpoint"]
    assert step["fraction"] == SNAPSHOTS.get(name, 1.0) and step["of_steps"] == 1500
    assert info["trained_with"].startswith("evo0-eval sim train ")
    assert info["data"]["condition"] == "base" and info["data"]["seed"] is not None
    err, base = info["train"]["error_mm"], info["train"]["mean_predictor_error_mm"]
    assert err[0] < base[0] and err[1] < base[1] and err[4] < base[4]


def test_a_tampered_builtin_snapshot_is_refused(tmp_path, monkeypatch):
    from evo0_eval.errors import UserError
    from evo0_eval.policies.learned import policy as mod
    from evo0_eval.policies.registry import make_policy

    for suffix in (".safetensors", ".json"):
        shutil.copy(mod.CHECKPOINTS / f"vision-fused@900{suffix}", tmp_path)
    monkeypatch.setattr(mod, "CHECKPOINTS", tmp_path)
    assert make_policy("learned:vision-fused@900").info["checkpoint"]["step"] == 900
    weights = tmp_path / "vision-fused@900.safetensors"
    weights.write_bytes(weights.read_bytes()[:-1] + b"x")
    with pytest.raises(UserError, match="does not match the sha256"):
        make_policy("learned:vision-fused@900")
    with pytest.raises(UserError, match="did you mean 'vision-fused@900'"):
        make_policy("learned:vision-fused@90")


def test_save_at_snapshots_say_how_they_were_made(tiny_demos, tmp_path):
    from evo0_eval.errors import UserError
    from evo0_eval.policies.learned.train import TrainConfig, parse_steps, train

    out = tmp_path / "m.safetensors"
    train(tiny_demos[0], out, TrainConfig(steps=5, channels=8, d=8, save_at=parse_steps("2,4")))
    snap = json.loads((tmp_path / "m@2.json").read_text())
    final = json.loads((tmp_path / "m.json").read_text())
    assert snap["checkpoint"] == {"step": 2, "of_steps": 5, "fraction": 0.4}
    assert final["checkpoint"]["step"] == 5 and snap["sha256"] != final["sha256"]
    assert snap["trained_with"] == final["trained_with"] and "--save-at 2,4" in snap["trained_with"]
    with pytest.raises(UserError, match="--save-at step 5 is not between"):
        TrainConfig(steps=5, save_at=(5,))
    with pytest.raises(UserError, match="--save-at takes optimiser steps"):
        parse_steps("2,x")


def _obs(z, step: int, with_images: bool):
    from evo0_eval.policies.base import Observation

    images = (
        {"base": z["base_rgb"][step], "base_depth": z["base_depth"][step]} if with_images else {}
    )
    return Observation(images, z["state"][step], "put the can on the coaster")


@pytest.fixture(scope="module")
def tiny_fused(tiny_demos, tmp_path_factory):
    from evo0_eval.policies.learned.train import TrainConfig, train

    path = tmp_path_factory.mktemp("fused") / "f.safetensors"
    train(tiny_demos[0], path, TrainConfig(kind="vision-fused", steps=2, channels=8, d=8))
    return path


def test_learned_policy_acts_and_resets(tiny_demos, tiny_fused):
    from evo0_eval.policies.learned.policy import DEFAULT_REPLAN_STEPS
    from evo0_eval.policies.registry import make_policy

    policy = make_policy(f"learned:{tiny_fused}")
    assert policy.depth_cameras == ("base",) and policy.replan_steps == DEFAULT_REPLAN_STEPS
    with np.load(tiny_demos[0] / "episode_00000.npz") as z:
        obs = _obs(z, 0, True)
    policy.reset("can_frontal", obs.instruction)
    action = policy.act(obs)
    assert action.shape == (5,) and np.all(np.isfinite(action)) and not policy.needs_images
    policy.reset("can_frontal", obs.instruction)
    assert policy.needs_images


@pytest.mark.parametrize("k", [1, 3, 7])
def test_replan_steps_k_asks_for_images_exactly_every_k_steps(tiny_demos, tiny_fused, k):
    """A fake observation stream that, like the env, renders only when asked: the policy
    looks at steps 0, k, 2k, ... and at no other, and each look re-plans."""
    from evo0_eval.policies.registry import make_policy

    policy = make_policy(f"learned:{tiny_fused}#replan_steps={k}")
    assert policy.replan_steps == k
    asked, plans = [], []
    with np.load(tiny_demos[0] / "episode_00000.npz") as z:
        t = len(z["state"])
        policy.reset("can_frontal", "x")
        for step in range(20):
            wants = policy.needs_images
            if wants:
                asked.append(step)
            policy.act(_obs(z, min(step, t - 1), wants))
            plans.append(dict(policy._poses["pick"]))
    assert asked == list(range(0, 20, k)) and policy.looks == len(asked)
    with np.load(tiny_demos[0] / "episode_00000.npz") as z:
        policy.reset("can_frontal", "x")
        policy.act(_obs(z, 0, True))
        if k > 1:  # a step between looks needs no image ...
            policy.act(_obs(z, 0, False))
        with pytest.raises(Exception, match="base camera image at each look"):
            for _ in range(k):  # ... but a look without one is refused
                policy.act(_obs(z, 0, False))


def test_learned_uri_options_are_checked(tiny_fused):
    from evo0_eval.errors import UserError
    from evo0_eval.policies.registry import make_policy

    with pytest.raises(UserError, match="no option 'horizon'"):
        make_policy(f"learned:{tiny_fused}#horizon=3")
    with pytest.raises(UserError, match="replan_steps must be a whole number >= 1"):
        make_policy(f"learned:{tiny_fused}#replan_steps=0")


def test_a_learned_sweep_binds_replan_steps_in_the_fragment():
    from evo0_eval.protocol.sweeps import Sweep, variant_uri

    s = Sweep(policy="evo0", parameter="replan_steps", values=[15])
    assert variant_uri("learned:vision-fused", s, 15) == "learned:vision-fused#replan_steps=15"


def test_labels_name_every_binding():
    from evo0_eval.report.tables.build import policy_labels
    from evo0_eval.store.reads.counts import CellCounts

    def cell(policy, *bindings):
        return CellCounts(1, "t", None, None, policy, bindings=frozenset(bindings))

    counts = {
        ("t", None, None, "evo0"): cell("evo0", "learned:vision-fused"),
        ("t", None, None, "pi0"): cell("pi0", "ws://h:8000#key=x"),
        ("t", None, None, "x"): cell("x"),
    }
    labels = policy_labels(("evo0", "pi0", "x"), counts)
    assert labels == {
        "evo0": "evo0 ← learned:vision-fused (sim-trained, not Evo-0 or pi0)",
        "pi0": "pi0 ← ws://h:8000",
        "x": "x",
    }


def test_the_controller_replans_pick_before_the_grasp_and_nothing_after_the_release():
    from evo0_eval.policies.learned.controller import CLOSE, RELEASE, ReplanningController

    def priv(pick, place):
        return {
            "episode_seed": 0,
            "camera": {"pos": [0.0, -1.0, 1.0]},
            "pick": {"pos": pick, "grasp_z": pick[2] + 0.01},
            "place": {"pos": place},
        }

    c = ReplanningController("learned:x")
    c.replan(priv([0.0, 0.0, 0.06], [0.0, 0.1, 0.06]))
    c.replan(priv([0.01, 0.0, 0.06], [0.0, 0.11, 0.06]))  # phase 0: pick and place move
    assert np.allclose(c._plan["pick"], [0.01, 0.0, 0.06])
    assert np.allclose(c._plan["place"], [0.0, 0.11, 0.06])
    c._phase = CLOSE + 1  # carrying: the pick stays, the place target is refreshed
    c.replan(priv([0.05, 0.05, 0.15], [0.0, 0.12, 0.06]))
    assert np.allclose(c._plan["pick"], [0.01, 0.0, 0.06]) and "offset" not in c._plan
    assert np.allclose(c._plan["place"], [0.0, 0.12, 0.06])
    c._phase = RELEASE + 1  # released: a look changes nothing
    c.replan(priv([0.0, 0.12, 0.06], [0.0, 0.13, 0.06]))
    assert np.allclose(c._plan["place"], [0.0, 0.12, 0.06])


def test_retraining_with_the_same_command_gives_the_same_sha256(tiny_demos, tmp_path):
    """Equal weights must give equal files (safetensors would write several metadata keys
    in hash-map order), so a sidecar's sha256 is reproducible from its `trained_with`."""
    from evo0_eval.policies.learned.train import TrainConfig, train

    config = TrainConfig(steps=3, channels=8, d=8)
    a = train(tiny_demos[0], tmp_path / "a" / "m.safetensors", config)
    b = train(tiny_demos[0], tmp_path / "b" / "m.safetensors", config)
    assert a["sha256"] == b["sha256"]
