"""A small reference policy with Evo-0's shape: ViT 2D tokens + geometry 3D tokens → fuser → actions.

Not a trained model: it exists so the torch adapter, the fuser and the sim loop can be driven
end to end without a GPU or a download. The vision encoder is a `transformers` SigLIP built
from a config with random weights (never `from_pretrained`), the geometry encoder a stand-in
for VGGT (per-view patch tokens, one frame-wise and one global self-attention layer, as VGGT
alternates the two), and the action head a small MLP over the pooled fused tokens, the
instruction's bytes and the state, emitting a (horizon, action_dim) chunk.

    evo0-eval run --policy evo0=torch:ref.safetensors --factory evo0_eval.policies.reference_policy:make
    python -m evo0_eval.policies.reference_policy ref.safetensors action_dim=5   # write a checkpoint
"""

from __future__ import annotations

import sys
from typing import Any

import torch
from torch import nn

from evo0_eval.policies.fuser import EvoFuser


class GeometryStandIn(nn.Module):
    """VGGT stand-in: 3D tokens (B, N, M_3D, d_3D) from images (B, N, 3, H, W)."""

    def __init__(self, image_size: int, patch_size: int, d_3d: int, heads: int):
        super().__init__()
        self.patchify = nn.Conv2d(3, d_3d, kernel_size=patch_size, stride=patch_size)
        self.position = nn.Parameter(torch.zeros(1, (image_size // patch_size) ** 2, d_3d))
        nn.init.normal_(self.position, std=0.02)
        layer: dict[str, Any] = dict(
            d_model=d_3d, nhead=heads, dim_feedforward=2 * d_3d, dropout=0.0, batch_first=True
        )
        self.frame_attention = nn.TransformerEncoderLayer(**layer)
        self.global_attention = nn.TransformerEncoderLayer(**layer)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        b, n = images.shape[:2]
        tokens = self.patchify(images.flatten(0, 1)).flatten(2).transpose(1, 2) + self.position
        tokens = self.frame_attention(tokens)  # within each view
        m = tokens.shape[1]
        tokens = self.global_attention(tokens.reshape(b, n * m, -1))  # across all views
        return tokens.reshape(b, n, m, -1)


class ReferencePolicy(nn.Module):
    """images (B, N, 3, H, W) in [0, 1], state (B, S), instructions [str] → (B, horizon, action_dim)."""

    def __init__(
        self,
        action_dim: int = 5,
        state_dim: int = 5,
        horizon: int = 8,
        cameras=("base", "wrist"),
        image_size: int = 64,
        patch_size: int = 16,
        width: int = 32,
        d_3d: int = 24,
        d: int = 32,
    ):
        super().__init__()
        from transformers import SiglipVisionConfig, SiglipVisionModel

        self.cameras = tuple(cameras)
        self.action_dim, self.state_dim, self.horizon, self.image_size = (
            action_dim,
            state_dim,
            horizon,
            image_size,
        )
        config = SiglipVisionConfig(
            hidden_size=width,
            intermediate_size=2 * width,
            num_hidden_layers=1,
            num_attention_heads=2,
            image_size=image_size,
            patch_size=patch_size,
        )
        self.vision = SiglipVisionModel(config)
        self.geometry = GeometryStandIn(image_size, patch_size, d_3d, heads=2)
        self.fuser = EvoFuser(d_2d=width, d_3d=d_3d, d=d)
        self.text = nn.EmbeddingBag(
            256, d, mode="mean"
        )  # instruction bytes: stands in for the VLM's prompt
        self.state_proj = nn.Linear(state_dim, d)
        self.head = nn.Sequential(
            nn.Linear(3 * d, 4 * d), nn.GELU(), nn.Linear(4 * d, horizon * action_dim)
        )

    def tokens(self, images: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """2D tokens (B, N, M_2D, width) and 3D tokens (B, N, M_3D, d_3D) for the fuser."""
        b, n = images.shape[:2]
        pixels = nn.functional.interpolate(
            images.flatten(0, 1), size=(self.image_size,) * 2, mode="bilinear", align_corners=False
        )
        pixels = (pixels - 0.5) / 0.5  # SigLIP's normalisation
        t_2d = self.vision(pixel_values=pixels).last_hidden_state
        t_3d = self.geometry(pixels.unflatten(0, (b, n)))
        return t_2d.unflatten(0, (b, n)), t_3d

    def _instructions(self, instructions: list[str], device) -> torch.Tensor:
        data = [torch.tensor(list(s.encode()), dtype=torch.long) for s in instructions]
        offsets = torch.tensor([0] + [len(x) for x in data[:-1]], dtype=torch.long).cumsum(0)
        return self.text(torch.cat(data).to(device), offsets.to(device))

    def forward(
        self, images: torch.Tensor, state: torch.Tensor, instructions: list[str]
    ) -> torch.Tensor:
        if images is None or images.dim() != 5 or images.shape[1] != len(self.cameras):
            shape = None if images is None else tuple(images.shape)
            raise ValueError(f"images must be (B, {len(self.cameras)}, 3, H, W), got {shape}")
        if state.shape[-1] != self.state_dim:
            raise ValueError(
                f"state has {state.shape[-1]} values, the policy was built for state_dim={self.state_dim}"
            )
        fused = self.fuser(*self.tokens(images))  # (B, N·M_2D, d)
        z = torch.cat(
            [
                fused.mean(dim=1),
                self._instructions(instructions, state.device),
                self.state_proj(state),
            ],
            -1,
        )
        return self.head(z).unflatten(-1, (self.horizon, self.action_dim))


def make(seed: int = 0, **kwargs) -> ReferencePolicy:
    """The `--factory` entry point: a ReferencePolicy with weights drawn from `seed`.

    The draw runs under a forked torch RNG, so building a policy never moves global random state.
    """
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return ReferencePolicy(**kwargs)


def save_checkpoint(path: str, seed: int = 0, **kwargs) -> None:
    """Write `make(seed, **kwargs)`'s weights as safetensors, for `torch:PATH`."""
    from safetensors.torch import save_file

    state = {k: v.contiguous() for k, v in make(seed, **kwargs).state_dict().items()}
    save_file(state, path)


def main(argv: list[str]) -> None:
    """python -m evo0_eval.policies.reference_policy OUT.safetensors [name=value ...]"""
    from evo0_eval.policies.torch_policy import parse_factory_kwargs

    if not argv or not argv[0].endswith(".safetensors"):
        sys.exit(
            "usage: python -m evo0_eval.policies.reference_policy OUT.safetensors [name=value ...]"
        )
    save_checkpoint(argv[0], **parse_factory_kwargs(",".join(argv[1:])))
    print(f"wrote {argv[0]}")


if __name__ == "__main__":
    main(sys.argv[1:])
