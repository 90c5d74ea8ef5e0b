"""Where a trial's episode lives on disk, and reading one back (the exporter's input).

The folder is a function of the trial's identity alone (campaign, sequence number, display
code), so the store needs no new column and any face can find a trial's episode again.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from evo0_eval.episodes.writer import DATA_FILE, FORMAT, META_FILE


def episode_dir(root: Path | str, campaign: int, seq: int, code: str) -> Path:
    return Path(root) / f"c{campaign}" / f"t{seq:04d}_{code}"


def episode_video(root: Path | str, campaign: int, seq: int, code: str) -> Path | None:
    """The first camera's video of a kept episode (what the report and console link)."""
    folder = episode_dir(root, campaign, seq, code)
    try:
        meta = json.loads((folder / META_FILE).read_text())
    except (OSError, ValueError):
        return None
    cams = meta.get("cameras") or {}
    if not cams:
        return None
    return folder / next(iter(cams.values()))["file"]


@dataclass(frozen=True)
class EpisodeFiles:
    folder: Path
    meta: dict[str, Any]
    timestamp: np.ndarray
    state: np.ndarray
    action: np.ndarray

    def video(self, camera: str) -> Path:
        return self.folder / self.meta["cameras"][camera]["file"]


def read_episode(folder: Path | str) -> EpisodeFiles | None:
    """A kept episode, or None where there is none (never recorded, or discarded)."""
    folder = Path(folder)
    try:
        meta = json.loads((folder / META_FILE).read_text())
    except (OSError, ValueError):
        return None
    if meta.get("format") != FORMAT:
        return None
    with np.load(folder / DATA_FILE) as rows:
        return EpisodeFiles(folder, meta, rows["timestamp"], rows["state"], rows["action"])
