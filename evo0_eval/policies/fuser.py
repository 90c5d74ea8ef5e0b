"""The Evo-0 fuser (paper, Method: "Proposed VLA Architecture"), exactly its equations.

One cross-attention layer per view: the ViT's 2D tokens are the queries, the geometry
encoder's (VGGT's) 3D tokens the keys and values, with projections shared across views:

    Q = t_2D W_Q,  K = t_3D W_K,  V = t_3D W_V
    t^i = softmax(Q^i (K^i)^T / sqrt(d)) V^i        for each view i = 1..N
    t   = Concat_i t^i

W_Q ∈ R^{d_2D×d} and W_K, W_V ∈ R^{d_3D×d} are plain matrices (no bias, no output projection,
no residual, a single head), because the paper writes none. Views never attend to each other.
"""

from __future__ import annotations

import math

import torch
from torch import nn


class EvoFuser(nn.Module):
    """Fuse per-view 2D tokens with 3D tokens; output (…, N·M_2D, d)."""

    def __init__(self, d_2d: int, d_3d: int, d: int):
        super().__init__()
        self.d = d
        self.W_Q = nn.Parameter(torch.empty(d_2d, d))
        self.W_K = nn.Parameter(torch.empty(d_3d, d))
        self.W_V = nn.Parameter(torch.empty(d_3d, d))
        for w in (self.W_Q, self.W_K, self.W_V):
            nn.init.xavier_uniform_(w)

    def per_view(self, t_2d: torch.Tensor, t_3d: torch.Tensor) -> torch.Tensor:
        """t^i for every view: (…, N, M_2D, d) from (…, N, M_2D, d_2D) and (…, N, M_3D, d_3D)."""
        if t_2d.shape[:-2] != t_3d.shape[:-2]:
            raise ValueError(
                f"2D tokens {tuple(t_2d.shape)} and 3D tokens {tuple(t_3d.shape)} "
                "must agree on the batch and view dimensions"
            )
        q = t_2d @ self.W_Q
        k = t_3d @ self.W_K
        v = t_3d @ self.W_V
        attention = torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(self.d), dim=-1)
        return attention @ v

    def forward(self, t_2d: torch.Tensor, t_3d: torch.Tensor) -> torch.Tensor:
        """t = Concat_i t^i: the views' token sequences laid end to end."""
        if t_2d.dim() < 3:
            raise ValueError(f"2D tokens must be (…, N, M_2D, d_2D), got {tuple(t_2d.shape)}")
        return self.per_view(t_2d, t_3d).flatten(-3, -2)
