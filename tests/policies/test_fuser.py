"""The Evo-0 fuser against the paper's equations."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from evo0_eval.policies.fuser import EvoFuser


def make_tokens(b=2, n=3, m2=5, m3=7, d2=8, d3=6, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.randn(b, n, m2, d2, generator=g), torch.randn(b, n, m3, d3, generator=g)


def fuser(d2=8, d3=6, d=4, seed=0):
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return EvoFuser(d2, d3, d)


def test_shapes_batched_and_unbatched():
    f = fuser()
    t2, t3 = make_tokens()
    assert f(t2, t3).shape == (2, 3 * 5, 4)
    assert f.per_view(t2, t3).shape == (2, 3, 5, 4)
    assert f(t2[0], t3[0]).shape == (3 * 5, 4)


def test_projections_are_three_shared_bias_free_matrices():
    f = fuser()
    assert {name: tuple(p.shape) for name, p in f.named_parameters()} == {
        "W_Q": (8, 4),
        "W_K": (6, 4),
        "W_V": (6, 4),
    }


def test_views_must_agree():
    t2, t3 = make_tokens()
    with pytest.raises(ValueError, match="batch and view"):
        fuser()(t2, t3[:, :2])


def test_views_are_processed_independently():
    f = fuser()
    t2, t3 = make_tokens()
    out = f(t2, t3)
    t2b, t3b = t2.clone(), t3.clone()
    t2b[:, 1] += 3.0
    t3b[:, 1] = torch.randn_like(t3b[:, 1])
    changed = f(t2b, t3b)
    m2 = t2.shape[2]
    torch.testing.assert_close(changed[:, :m2], out[:, :m2], rtol=0, atol=0)  # view 1 untouched
    torch.testing.assert_close(
        changed[:, 2 * m2 :], out[:, 2 * m2 :], rtol=0, atol=0
    )  # view 3 untouched
    assert not torch.allclose(changed[:, m2 : 2 * m2], out[:, m2 : 2 * m2])  # view 2 moved


def test_equals_a_direct_computation_of_the_equations():
    f = fuser().double()
    t2, t3 = (t.double() for t in make_tokens(m2=4, m3=9))
    wq, wk, wv = (w.detach().numpy() for w in (f.W_Q, f.W_K, f.W_V))
    d = wq.shape[1]
    expected = []
    for b in range(t2.shape[0]):
        views = []
        for i in range(t2.shape[1]):
            q, k, v = t2[b, i].numpy() @ wq, t3[b, i].numpy() @ wk, t3[b, i].numpy() @ wv
            logits = q @ k.T / np.sqrt(d)
            weights = np.exp(logits - logits.max(axis=1, keepdims=True))
            weights /= weights.sum(axis=1, keepdims=True)
            views.append(weights @ v)
        expected.append(np.concatenate(views, axis=0))
    np.testing.assert_allclose(
        f(t2, t3).detach().numpy(), np.stack(expected), rtol=1e-12, atol=1e-12
    )


def test_every_projection_gets_gradient():
    f = fuser()
    t2, t3 = make_tokens()
    f(t2, t3).square().sum().backward()
    assert all(p.grad is not None and p.grad.abs().sum() > 0 for p in f.parameters())
