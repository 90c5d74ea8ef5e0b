"""One trial's episode, written while it runs: an MP4 per camera encoded frame by frame with
PyAV (so memory stays flat however long the trial), and the rows (timestamp, state, action)
kept as small arrays until `keep()` writes them beside the videos.

The folder is written under a `.part` name and renamed into place by `keep()`, so a crashed
or voided trial never leaves an episode that looks complete; `discard()` removes it.
"""

from __future__ import annotations

import json
import os
import shutil
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from evo0_eval.errors import UserError

FORMAT = "evo0-episode/1"
META_FILE = "episode.json"
DATA_FILE = "data.npz"
CODEC = "libx264"  # H.264 in yuv420p: what LeRobot's readers and every browser decode


@dataclass(frozen=True)
class EpisodeMeta:
    """What identifies the episode. `policy` is set only where the campaign is revealed when
    the file is written (an unblinded protocol); a blinded run's files carry the code alone."""

    campaign: int
    trial: int
    seq: int
    code: str
    task: str
    condition: str | None
    level: str | None
    initial: int
    instruction: str
    source: str  # "sim" or "router"
    policy: str | None = None
    extra: dict[str, Any] = field(default_factory=dict)


class _Video:
    """One camera's stream; opened at its first frame (its size is the frame's)."""

    def __init__(self, path: Path, fps: int):
        self.path, self.fps = path, fps
        self.container: Any = None
        self.stream: Any = None
        self.frames = 0
        self.shape: tuple[int, int, int] | None = None

    def add(self, image: np.ndarray) -> None:
        import av

        image = _rgb(image)
        if self.container is None:
            h, w = image.shape[:2]
            if h % 2 or w % 2:
                raise UserError(
                    f"cannot encode a {h}x{w} camera image: H.264 needs an even height and width",
                    location=f"record camera {self.path.stem}",
                )
            self.shape = (h, w, 3)
            self.container = av.open(str(self.path), mode="w")
            self.stream = self.container.add_stream(CODEC, rate=self.fps)
            self.stream.width, self.stream.height, self.stream.pix_fmt = w, h, "yuv420p"
            # a keyframe every other frame: readers seek to any timestamp cheaply
            self.stream.options = {"g": "2", "crf": "23", "preset": "ultrafast"}
        elif image.shape != self.shape:
            raise UserError(
                f"camera image changed size mid-episode ({self.shape} -> {image.shape})",
                location=f"record camera {self.path.stem}",
            )
        frame = av.VideoFrame.from_ndarray(image, format="rgb24")
        frame.pts = self.frames
        for packet in self.stream.encode(frame):
            self.container.mux(packet)
        self.frames += 1

    def close(self) -> None:
        if self.container is None:
            return
        for packet in self.stream.encode():
            self.container.mux(packet)
        self.container.close()
        self.container = None


def _rgb(image: np.ndarray) -> np.ndarray:
    a = np.asarray(image)
    if a.ndim == 3 and a.shape[0] == 3 and a.shape[-1] != 3:  # CHW (openpi clients send both)
        a = np.moveaxis(a, 0, -1)
    if a.dtype != np.uint8:
        a = (np.clip(a, 0.0, 1.0) * 255).round().astype(np.uint8) if a.max(initial=0) <= 1.0 else a
        a = np.clip(a, 0, 255).astype(np.uint8)
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=-1)
    return np.ascontiguousarray(a[..., :3])


class EpisodeWriter:
    """`add()` once per recorded step, then `keep()` (returns the folder) or `discard()`."""

    def __init__(self, directory: Path | str, cameras: Sequence[str], fps: int, meta: EpisodeMeta):
        self.final = Path(directory)
        self.tmp = self.final.with_name(self.final.name + ".part")
        self.cameras, self.fps, self.meta = tuple(cameras), int(fps), meta
        shutil.rmtree(self.tmp, ignore_errors=True)  # a crashed earlier attempt's leftovers
        self.tmp.mkdir(parents=True)
        self._videos = {c: _Video(self.tmp / f"{c}.mp4", self.fps) for c in self.cameras}
        self._rows: dict[str, list] = {"timestamp": [], "state": [], "action": []}

    @property
    def frames(self) -> int:
        return len(self._rows["timestamp"])

    def add(self, timestamp: float, images: Mapping[str, np.ndarray], state, action) -> None:
        """One row: every recorded camera's frame, the state and the action taken from it."""
        missing = [c for c in self.cameras if c not in images]
        if missing:
            raise UserError(
                f"no image {missing[0]!r} to record; images here: {', '.join(sorted(images))}",
                location="record.cameras",
            )
        for cam in self.cameras:
            self._videos[cam].add(images[cam])
        self._rows["timestamp"].append(float(timestamp))
        self._rows["state"].append(np.asarray(state, dtype=np.float32).ravel())
        self._rows["action"].append(np.asarray(action, dtype=np.float32).ravel())

    def _close_videos(self) -> None:
        for v in self._videos.values():
            v.close()

    def keep(self) -> Path | None:
        """Finish the videos, write the rows and the metadata, move the folder into place."""
        self._close_videos()
        if not self.frames:
            self.discard()
            return None
        rows = {
            k: np.stack(v) if k != "timestamp" else np.asarray(v) for k, v in self._rows.items()
        }
        np.savez(
            self.tmp / DATA_FILE,
            timestamp=rows["timestamp"],
            state=rows["state"],
            action=rows["action"],
        )
        meta = {
            "format": FORMAT,
            **asdict(self.meta),
            "fps": self.fps,
            "frames": self.frames,
            "cameras": {
                c: {"file": f"{c}.mp4", "shape": list(v.shape or ()), "frames": v.frames}
                for c, v in self._videos.items()
            },
            "state_dim": int(rows["state"].shape[1]),
            "action_dim": int(rows["action"].shape[1]),
        }
        if meta["policy"] is None:
            del meta["policy"]  # a blinded file has no such key at all
        (self.tmp / META_FILE).write_text(json.dumps(meta, indent=1, sort_keys=True))
        if self.final.exists():
            shutil.rmtree(self.final)
        os.replace(self.tmp, self.final)
        return self.final

    def discard(self) -> None:
        self._close_videos()
        shutil.rmtree(self.tmp, ignore_errors=True)
