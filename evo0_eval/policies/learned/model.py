"""Two small perception models that regress what the pick-and-place task needs from pixels.

Both share one backbone: a three-layer CNN over the base RGB image (plus two coordinate
channels, CoordConv) whose last feature map is read out by a spatial softmax (Levine et al.,
"End-to-End Training of Deep Visuomotor Policies"): each channel becomes an expected image
location, the standard way to regress positions from few images.

- **vision-2d**: keypoints only (RGB in, 2D evidence out) — like a 2D-only VLA, depth along
  the camera ray must be guessed from image position and apparent size.
- **vision-fused**: the feature map's cells are the 2D tokens; geometry tokens come from the
  rendered depth back-projected to camera-frame points with the intrinsics (one token per
  feature-map cell: mean xyz and colour of its pixels, through a small MLP — standing in for
  VGGT, which cannot be downloaded here). The shipped Evo-0 fuser (`policies/fuser.py`)
  cross-attends 2D tokens (queries) to 3D tokens (keys/values); the fused tokens are read
  out at every keypoint with the same spatial-softmax weights.

Outputs are the 7 labels of `policies/learned/labels.LABELS`, normalised by the training set's mean
and std (kept as buffers, so a checkpoint is self-contained).
"""

from __future__ import annotations

import math

import torch
from torch import nn

from evo0_eval.policies.fuser import EvoFuser

KINDS = ("vision-2d", "vision-fused")
N_OUT = 7
MAX_DEPTH_M = 3.0  # background beyond the table (the far plane) is clipped to this


def coords(n: int, h: int, w: int, device=None) -> torch.Tensor:
    ys = torch.linspace(-1, 1, h, device=device).view(1, 1, h, 1).expand(n, 1, h, w)
    xs = torch.linspace(-1, 1, w, device=device).view(1, 1, 1, w).expand(n, 1, h, w)
    return torch.cat([xs, ys], 1)


def backproject(depth: torch.Tensor, fovy_deg: float) -> torch.Tensor:
    """(N,H,W) depth along the camera axis -> (N,3,H,W) camera-frame points (MuJoCo camera:
    x right, y up, looking along -z), square pixels, principal point at the image centre."""
    _n, h, w = depth.shape
    f = (h / 2) / math.tan(math.radians(fovy_deg) / 2)
    u = torch.arange(w, dtype=depth.dtype, device=depth.device) + 0.5 - w / 2
    v = torch.arange(h, dtype=depth.dtype, device=depth.device) + 0.5 - h / 2
    d = depth.clamp(max=MAX_DEPTH_M)
    x = d * u.view(1, 1, w) / f
    y = -d * v.view(1, h, 1) / f
    return torch.stack([x, y, -d], 1)


class PoseNet(nn.Module):
    """RGB (and, for vision-fused, depth) -> normalised task poses."""

    label_mean: torch.Tensor  # buffers (register_buffer in __init__)
    label_std: torch.Tensor

    def __init__(
        self, kind: str = "vision-2d", channels: int = 32, d: int = 32, fovy_deg: float = 50.0
    ):
        super().__init__()
        if kind not in KINDS:
            raise ValueError(f"unknown model kind {kind!r}; known: {', '.join(KINDS)}")
        self.kind, self.fovy_deg, self.channels = kind, float(fovy_deg), channels
        self.backbone = nn.Sequential(
            nn.Conv2d(5, 16, 5, stride=2, padding=2),
            nn.ReLU(),
            nn.Conv2d(16, 32, 3, stride=2, padding=1),
            nn.ReLU(),
            nn.Conv2d(32, channels, 3, stride=2, padding=1),
        )
        self.temperature = nn.Parameter(torch.ones(1))
        readout = 2 * channels
        if kind == "vision-fused":
            self.geometry = nn.Sequential(nn.Linear(6, d), nn.ReLU(), nn.Linear(d, d))
            self.fuser = EvoFuser(d_2d=channels, d_3d=d, d=d)
            readout += channels * d
        self.head = nn.Sequential(nn.Linear(readout, 128), nn.ReLU(), nn.Linear(128, N_OUT))
        self.register_buffer("label_mean", torch.zeros(N_OUT))
        self.register_buffer("label_std", torch.ones(N_OUT))

    def forward(self, rgb: torch.Tensor, depth: torch.Tensor | None = None) -> torch.Tensor:
        """rgb (N,3,H,W) in [0,1]; depth (N,H,W) metres (vision-fused only)."""
        n, _, h, w = rgb.shape
        feat = self.backbone(torch.cat([rgb - 0.5, coords(n, h, w, rgb.device)], 1))
        _, _c, fh, fw = feat.shape
        attn = torch.softmax(feat.flatten(2) / self.temperature, dim=-1)  # (N,C,fh*fw)
        grid = coords(1, fh, fw, rgb.device).flatten(2)[0]  # (2, fh*fw)
        keypoints = torch.einsum("ncp,kp->nck", attn, grid).flatten(1)
        parts = [keypoints]
        if self.kind == "vision-fused":
            if depth is None:
                raise ValueError("vision-fused needs the depth image")
            parts.append(self._fused(rgb, depth, feat, attn, (fh, fw)))
        return self.head(torch.cat(parts, 1))

    def _fused(self, rgb, depth, feat, attn, size) -> torch.Tensor:
        """Cross-attend 2D tokens to geometry tokens, read fused tokens out at the keypoints."""
        points = backproject(depth, self.fovy_deg)
        cells = nn.functional.adaptive_avg_pool2d(torch.cat([points, rgb], 1), size)
        t_3d = self.geometry(cells.flatten(2).transpose(1, 2))  # (N, M, d)
        t_2d = feat.flatten(2).transpose(1, 2)  # (N, M, C)
        fused = self.fuser(t_2d.unsqueeze(1), t_3d.unsqueeze(1))  # one view: (N, M, d)
        return torch.einsum("ncp,npd->ncd", attn, fused).flatten(1)

    def predict(self, rgb: torch.Tensor, depth: torch.Tensor | None = None) -> torch.Tensor:
        """Poses in metres (the labels' units)."""
        return self(rgb, depth) * self.label_std + self.label_mean


def to_tensors(rgb, depth=None) -> tuple[torch.Tensor, torch.Tensor | None]:
    """uint8 (N,H,W,3) and float (N,H,W) numpy arrays -> model inputs."""
    x = torch.as_tensor(rgb).permute(0, 3, 1, 2).float() / 255.0
    return x, (None if depth is None else torch.as_tensor(depth).float())
