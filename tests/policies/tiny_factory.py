"""Small module factories for the torch adapter tests (named as `tiny_factory:NAME`)."""

from __future__ import annotations

import torch
from torch import nn


class Tiny(nn.Module):
    """Action chunk = a linear map of the state, plus the mean pixel; counts its calls."""

    def __init__(
        self, state_dim=5, action_dim=5, horizon=6, cameras=("base", "wrist"), output="chunk"
    ):
        super().__init__()
        self.cameras = tuple(cameras)
        self.horizon, self.action_dim, self.output = horizon, action_dim, output
        self.linear = nn.Linear(state_dim, horizon * action_dim)
        self.register_buffer("scale", torch.ones(1))
        self.calls = 0
        self.seen_images = []

    def forward(self, images, state, instructions):
        self.calls += 1
        self.seen_images.append(images)
        out = self.linear(state).unflatten(-1, (self.horizon, self.action_dim)) * self.scale
        if images is not None:
            out = out + images.mean()
        if self.output == "nan":
            out = out * float("nan")
        elif self.output == "flat":
            out = out.flatten()
        elif self.output == "crash":
            raise RuntimeError("mat1 and mat2 shapes cannot be multiplied\nsecond line")
        return out


def make(**kwargs) -> Tiny:
    torch.manual_seed(0)  # test-only: deterministic weights for comparisons
    return Tiny(**kwargs)


def not_a_module(**kwargs):
    return "nope"


NOT_CALLABLE = 3


def make_blind(**kwargs) -> Tiny:
    """A camera-free module, so a CLI sim test needs no rendering."""
    torch.manual_seed(0)
    return Tiny(cameras=(), **kwargs)
