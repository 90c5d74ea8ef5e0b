"""The reference policy: transformers vision encoder with random weights, fuser, action head."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from evo0_eval.policies.base import Observation
from evo0_eval.policies.fuser import EvoFuser
from evo0_eval.policies.reference_policy import ReferencePolicy, main, make, save_checkpoint
from evo0_eval.policies.torch_policy import TorchPolicy

FACTORY = "evo0_eval.policies.reference_policy:make"


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    path = tmp_path_factory.mktemp("ref") / "ref.safetensors"
    save_checkpoint(str(path), seed=3)
    return path


@pytest.mark.slow
def test_built_from_a_config_with_the_fuser_inside():
    from transformers import SiglipVisionModel

    model = make()
    assert isinstance(model, ReferencePolicy) and isinstance(model.vision, SiglipVisionModel)
    assert isinstance(model.fuser, EvoFuser)
    assert model.vision.config.hidden_size == model.fuser.W_Q.shape[0]


def test_seeded_weights_leave_global_rng_alone():
    before = torch.random.get_rng_state()
    a, b, c = make(seed=1), make(seed=1), make(seed=2)
    assert torch.equal(torch.random.get_rng_state(), before)
    assert torch.equal(a.fuser.W_Q, b.fuser.W_Q) and not torch.equal(a.fuser.W_Q, c.fuser.W_Q)


def test_forward_shape_and_uses_every_view():
    model = make(horizon=4, action_dim=5).eval()
    images = torch.rand(2, 2, 3, 48, 64)
    out = model(images, torch.zeros(2, 5), ["pick the can", ""])
    assert out.shape == (2, 4, 5) and torch.isfinite(out).all()
    moved = images.clone()
    moved[:, 1] = torch.rand_like(moved[:, 1])
    assert not torch.allclose(model(moved, torch.zeros(2, 5), ["pick the can", ""]), out)


def test_wrong_state_width_is_explained():
    with pytest.raises(ValueError, match="state_dim=5"):
        make()(torch.rand(1, 2, 3, 64, 64), torch.zeros(1, 8), ["x"])


def test_act_on_a_fake_observation_through_the_torch_adapter(checkpoint, observation):
    gripper = Observation(
        images=observation.images, state=np.zeros(5, np.float32), instruction="pick the can"
    )
    policy = TorchPolicy.from_uri(
        f"torch:{checkpoint}", factory=FACTORY, action_dim=5, factory_kwargs="seed=0"
    )
    rows = [policy.act(gripper) for _ in range(8)]
    assert all(r.shape == (5,) and r.dtype == np.float64 and np.isfinite(r).all() for r in rows)
    # Loaded weights are the checkpoint's (seed 3), not the factory's fresh ones (seed 0).
    assert torch.equal(policy.module.fuser.W_Q, make(seed=3).fuser.W_Q)


def test_panda_sized_policy(tmp_path, observation):
    path = tmp_path / "panda.safetensors"
    main([str(path), "action_dim=8", "state_dim=8", "horizon=10"])
    policy = TorchPolicy.from_uri(
        f"torch:{path}", factory=FACTORY, factory_kwargs="action_dim=8,state_dim=8,horizon=10"
    )
    assert policy.act(observation).shape == (8,)
