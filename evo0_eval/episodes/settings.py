"""What a run records: the protocol's `record:` block, or `run --record` on the command line
(the protocol's cameras and fps when it has them, the backend's cameras otherwise)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

DEFAULT_DIRECTORY = "reports/episodes"
DEFAULT_FPS = 10


@dataclass(frozen=True)
class RecordSettings:
    """Plain data (it crosses into sim worker processes with the job)."""

    cameras: tuple[str, ...]
    fps: int = DEFAULT_FPS
    directory: str = DEFAULT_DIRECTORY


def record_settings(
    protocol,
    flag: bool,
    default_cameras: Sequence[str],
    directory: str = DEFAULT_DIRECTORY,
) -> RecordSettings | None:
    """None when nothing is recorded: no `--record` and no `record: {episodes: true}`."""
    block = protocol.record
    if block is not None and not block.episodes and not flag:
        return None
    if block is None and not flag:
        return None
    if block is not None:
        return RecordSettings(tuple(block.cameras), block.fps, str(directory))
    return RecordSettings(tuple(default_cameras), DEFAULT_FPS, str(directory))
