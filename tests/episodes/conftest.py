"""Episode tests: a tiny sim protocol that records, and a campaign run in process."""

from __future__ import annotations

import textwrap
from pathlib import Path

PROTOCOL = """\
name: rec
version: "1"
seed: 3
policies: {baseline: pi0, compare: [evo0]}
failure_tags: [no_grasp, timeout]
sim:
  policies: {pi0: "scripted:noisy?lateral_mm=40&depth_mm=40&seed=2", evo0: "scripted:oracle"}
tasks:
  - {id: centering, title: c, instruction: center the gripper over the ring, trials: 1,
     score: {kind: rings, max: 5}, sim: {scene: centering, time_limit_s: 1.0}}
"""


def write(tmp_path: Path, extra: str = "", name: str = "p.yaml") -> Path:
    path = tmp_path / name
    path.write_text(PROTOCOL + textwrap.dedent(extra))
    return path
