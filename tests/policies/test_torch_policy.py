"""TorchPolicy: factory from the command line, strict checkpoint loading, chunks, bad outputs."""

from __future__ import annotations

import numpy as np
import pytest
import tiny_factory
import torch
from safetensors.torch import save_file

from evo0_eval.errors import UserError
from evo0_eval.policies.base import Observation, PolicyError
from evo0_eval.policies.registry import make_policy
from evo0_eval.policies.torch_policy import TorchPolicy, parse_factory_kwargs

FACTORY = "tiny_factory:make"


@pytest.fixture
def ckpt(tmp_path):
    path = tmp_path / "tiny.safetensors"
    save_file(tiny_factory.make().state_dict(), str(path))
    return path


@pytest.fixture
def gripper_obs(observation):
    return Observation(
        images=observation.images, state=np.arange(5, dtype=np.float32), instruction="pick"
    )


def direct_chunk(obs: Observation, **kwargs) -> np.ndarray:
    module = tiny_factory.make(**kwargs).eval()
    imgs = [torch.from_numpy(obs.images[c]).permute(2, 0, 1).float() for c in ("base", "wrist")]
    imgs = [
        imgs[0],
        torch.nn.functional.interpolate(
            imgs[1][None], size=imgs[0].shape[-2:], mode="bilinear", align_corners=False
        )[0],
    ]
    with torch.no_grad():
        return module(
            torch.stack(imgs)[None] / 255, torch.from_numpy(obs.state)[None], [obs.instruction]
        )[0].numpy()


def test_safetensors_checkpoint_runs_and_matches_the_module(ckpt, gripper_obs):
    policy = TorchPolicy.from_uri(f"torch:{ckpt}", factory=FACTORY, replan_steps=None, action_dim=5)
    rows = np.stack([policy.act(gripper_obs) for _ in range(6)])
    np.testing.assert_allclose(rows, direct_chunk(gripper_obs), rtol=1e-5, atol=1e-5)
    assert policy.module.calls == 1 and policy.needs_images and not policy.is_test_double
    assert policy.latency_summary()["policy_calls"] == 1


def test_pt_state_dict_checkpoint(tmp_path, gripper_obs):
    path = tmp_path / "tiny.pt"
    torch.save({"state_dict": tiny_factory.make().state_dict()}, path)
    policy = TorchPolicy.from_uri(f"torch:{path}", factory=FACTORY)
    assert policy.act(gripper_obs).shape == (5,)


def test_registry_builds_torch_policies(ckpt):
    policy = make_policy(f"torch:{ckpt}", factory=FACTORY, device="cpu")
    assert isinstance(policy, TorchPolicy) and policy.uri == f"torch:{ckpt}"


@pytest.mark.parametrize("replan, calls", [(4, 3), (1, 10), (None, 2), ("2", 5)])
def test_chunks_run_open_loop_then_requery(ckpt, gripper_obs, replan, calls):
    policy = TorchPolicy.from_uri(f"torch:{ckpt}", factory=FACTORY, replan_steps=replan)
    for _ in range(10):
        policy.act(gripper_obs)
    assert policy.module.calls == calls
    policy.reset("t", "i")
    policy.act(gripper_obs)
    assert policy.module.calls == calls + 1


def test_mismatched_checkpoint_names_missing_unexpected_and_misshaped_tensors(tmp_path):
    state = tiny_factory.make(state_dim=7).state_dict()
    del state["scale"]
    state["extra.weight"] = torch.zeros(2)
    path = tmp_path / "bad.safetensors"
    save_file(state, str(path))
    with pytest.raises(UserError) as info:
        TorchPolicy.from_uri(f"torch:{path}", factory=FACTORY)
    message = str(info.value)
    assert "missing 1: scale" in message and "unexpected 1: extra.weight" in message
    assert "linear.weight (30, 7) vs (30, 5)" in message and str(path) in message


def test_factory_arguments_from_the_command_line(tmp_path, gripper_obs):
    path = tmp_path / "wide.safetensors"
    save_file(tiny_factory.make(action_dim=8, horizon=2).state_dict(), str(path))
    policy = TorchPolicy.from_uri(
        f"torch:{path}", factory=FACTORY, factory_kwargs="action_dim=8, horizon=2"
    )
    assert policy.act(gripper_obs).shape == (8,)
    assert parse_factory_kwargs("a=1,b=0.5,c=[x, y],d=true") == {
        "a": 1,
        "b": 0.5,
        "c": ["x", "y"],
        "d": True,
    }
    with pytest.raises(UserError, match="rejected its arguments"):
        TorchPolicy.from_uri(f"torch:{path}", factory=FACTORY, factory_kwargs="bogus=1")


@pytest.mark.parametrize(
    "factory, reason",
    [
        (None, "need a module factory"),
        ("tiny_factory", "pkg.module:function"),
        ("no_such_pkg_xyz.mod:make", "cannot import factory module"),
        ("tiny_factory:nothing", "no attribute"),
        ("tiny_factory:NOT_CALLABLE", "not callable"),
        ("tiny_factory:not_a_module", "not a torch.nn.Module"),
    ],
)
def test_bad_factories_are_user_errors(ckpt, factory, reason):
    with pytest.raises(UserError, match=reason):
        TorchPolicy.from_uri(f"torch:{ckpt}", factory=factory)


@pytest.mark.parametrize(
    "uri, reason",
    [("torch:", "torch:CHECKPOINT"), ("torch:/no/such.safetensors", "does not exist")],
)
def test_bad_checkpoint_paths(uri, reason):
    with pytest.raises(UserError, match=reason):
        TorchPolicy.from_uri(uri, factory=FACTORY)


def test_unreadable_or_foreign_checkpoints(tmp_path):
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"not a safetensors file")
    with pytest.raises(UserError, match="cannot read checkpoint"):
        TorchPolicy.from_uri(f"torch:{junk}", factory=FACTORY)
    odd = tmp_path / "weights.npz"
    odd.write_bytes(b"")
    with pytest.raises(UserError, match="must be .safetensors"):
        TorchPolicy.from_uri(f"torch:{odd}", factory=FACTORY)
    listy = tmp_path / "list.pt"
    torch.save([torch.zeros(1)], listy)
    with pytest.raises(UserError, match="not a state dict"):
        TorchPolicy.from_uri(f"torch:{listy}", factory=FACTORY)


@pytest.mark.skipif(
    torch.cuda.is_available(), reason="checks the message shown where CUDA is missing"
)
def test_cuda_unavailable_is_a_clear_error(ckpt):
    with pytest.raises(UserError, match="CUDA is not available here.*use --device cpu"):
        TorchPolicy.from_uri(f"torch:{ckpt}", factory=FACTORY, device="cuda")


@pytest.mark.parametrize("device", ["tpu", "mps"])
def test_unknown_devices_are_user_errors(ckpt, device):
    with pytest.raises(UserError, match="device"):
        TorchPolicy.from_uri(f"torch:{ckpt}", factory=FACTORY, device=device)


@pytest.mark.parametrize(
    "output, kwargs, reason",
    [
        ("nan", {}, "NaN or inf"),
        ("crash", {}, "module raised RuntimeError: mat1 and mat2 shapes cannot be multiplied$"),
        ("flat", {}, None),
        ("chunk", {"action_dim": 7}, r"shape \(5,\), expected \(7,\)"),
    ],
)
def test_bad_outputs_are_policy_errors(ckpt, gripper_obs, output, kwargs, reason):
    policy = TorchPolicy.from_uri(f"torch:{ckpt}", factory=FACTORY, **kwargs)
    policy.module.output = output
    if reason is None:  # a flat (horizon*dim,) vector is read as one row of the wrong width
        policy._dim = 5
        reason = r"shape \(30,\), expected \(5,\)"
    with pytest.raises(PolicyError, match=reason):
        policy.act(gripper_obs)


def test_module_without_cameras_gets_no_images(tmp_path, gripper_obs):
    path = tmp_path / "blind.safetensors"
    save_file(tiny_factory.make(cameras=()).state_dict(), str(path))
    policy = TorchPolicy.from_uri(f"torch:{path}", factory=FACTORY, factory_kwargs={"cameras": ()})
    assert not policy.needs_images
    policy.act(Observation(images={}, state=gripper_obs.state, instruction="x"))
    assert policy.module.seen_images == [None]


def test_missing_camera_is_a_user_error(ckpt, gripper_obs):
    policy = TorchPolicy.from_uri(f"torch:{ckpt}", factory=FACTORY)
    with pytest.raises(UserError, match="needs camera"):
        policy.act(
            Observation(
                images={"base": gripper_obs.images["base"]},
                state=gripper_obs.state,
                instruction="x",
            )
        )
