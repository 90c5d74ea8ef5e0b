"""The files of a LeRobot dataset (format v3.0), written with pyarrow: one data parquet, one
episodes-metadata parquet, `meta/tasks.parquet`, `meta/info.json`, `meta/stats.json`, and
each episode's camera videos as their own MP4 (v3 lets an episode name its video file and
the time span in it; one file per episode means no re-encoding, and the file is the one
recorded during the trial).

Layout and field names follow LeRobot's v3.0 format (`meta/info.json`'s `data_path` and
`video_path` templates, `chunk-XXX/file-YYY`), as read by `ledataset.LeRobotDataset` and
checked by `lerobot-doctor` (tests/episodes/test_lerobot_readers.py runs both).
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

CODEBASE_VERSION = "v3.0"
CHUNK_SIZE = 1000  # files per chunk folder, as LeRobot's default
DATA_PATH = "data/chunk-{chunk_index:03d}/file-{file_index:03d}.parquet"
VIDEO_PATH = "videos/{video_key}/chunk-{chunk_index:03d}/file-{file_index:03d}.mp4"
EPISODES_PATH = "meta/episodes/chunk-000/file-000.parquet"


@dataclass(frozen=True)
class Layout:
    """What every episode of the dataset shares (checked before anything is written)."""

    fps: int
    cameras: tuple[str, ...]
    shapes: dict[str, tuple[int, int, int]]
    state_dim: int
    action_dim: int
    robot_type: str

    def video_key(self, camera: str) -> str:
        return f"observation.images.{camera}"

    def features(self, video_info: dict[str, dict]) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for cam in self.cameras:
            out[self.video_key(cam)] = {
                "dtype": "video",
                "shape": list(self.shapes[cam]),
                "names": ["height", "width", "channels"],
                "info": video_info[cam],
            }
        out["observation.state"] = {
            "dtype": "float32",
            "shape": [self.state_dim],
            "names": [f"state_{i}" for i in range(self.state_dim)],
        }
        out["action"] = {
            "dtype": "float32",
            "shape": [self.action_dim],
            "names": [f"action_{i}" for i in range(self.action_dim)],
        }
        for name, dtype in (
            ("timestamp", "float32"),
            ("frame_index", "int64"),
            ("episode_index", "int64"),
            ("index", "int64"),
            ("task_index", "int64"),
        ):
            out[name] = {"dtype": dtype, "shape": [1], "names": None}
        return out


def chunk_file(index: int) -> tuple[int, int]:
    return divmod(index, CHUNK_SIZE)


def video_info(path: Path, fps: int) -> dict[str, Any]:
    """The stream facts LeRobot's info.json records per video feature (read with PyAV)."""
    import av

    with av.open(str(path)) as container:
        stream = container.streams.video[0]
        return {
            "video.height": stream.height,
            "video.width": stream.width,
            "video.codec": stream.codec_context.name,
            "video.pix_fmt": stream.pix_fmt,
            "video.is_depth_map": False,
            "video.fps": fps,
            "video.channels": 3,
            "has_audio": False,
        }


def copy_video(src: Path, root: Path, key: str, episode: int) -> None:
    chunk, file = chunk_file(episode)
    dest = root / VIDEO_PATH.format(video_key=key, chunk_index=chunk, file_index=file)
    dest.parent.mkdir(parents=True, exist_ok=True)
    shutil.copyfile(src, dest)


def _fixed(values: np.ndarray, dim: int):
    import pyarrow as pa

    flat = pa.array(np.ascontiguousarray(values, dtype=np.float32).ravel(), pa.float32())
    return pa.FixedSizeListArray.from_arrays(flat, dim)


def write_data(root: Path, layout: Layout, frames: dict[str, np.ndarray]) -> None:
    """Every frame of every episode in one parquet (small rows: state, action, indices)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    table = pa.table(
        {
            "observation.state": _fixed(frames["state"], layout.state_dim),
            "action": _fixed(frames["action"], layout.action_dim),
            "timestamp": pa.array(frames["timestamp"], pa.float32()),
            "frame_index": pa.array(frames["frame_index"], pa.int64()),
            "episode_index": pa.array(frames["episode_index"], pa.int64()),
            "index": pa.array(np.arange(len(frames["timestamp"])), pa.int64()),
            "task_index": pa.array(frames["task_index"], pa.int64()),
        }
    )
    path = root / DATA_PATH.format(chunk_index=0, file_index=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path, compression="snappy")


def write_episodes(root: Path, rows: list[dict[str, Any]], schema_fields: Sequence) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    schema = pa.schema(list(schema_fields))
    table = pa.Table.from_pylist(rows, schema=schema)
    path = root / EPISODES_PATH
    path.parent.mkdir(parents=True, exist_ok=True)
    pq.write_table(table, path, compression="snappy")


def write_tasks(root: Path, tasks: list[str]) -> None:
    """`meta/tasks.parquet`: the task string is the (pandas) index, `task_index` the column,
    which is how LeRobot stores it (pandas metadata in the parquet schema)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    index = "__index_level_0__"  # an unnamed pandas index, as pandas itself writes one
    table = pa.table({"task_index": pa.array(range(len(tasks)), pa.int64()), index: tasks})
    pandas_meta = {
        "index_columns": [index],
        "column_indexes": [],
        "columns": [
            {"name": "task_index", "field_name": "task_index", "pandas_type": "int64",
             "numpy_type": "int64", "metadata": None},
            {"name": None, "field_name": index, "pandas_type": "unicode",
             "numpy_type": "object", "metadata": None},
        ],
        "creator": {"library": "pyarrow", "version": pa.__version__},
        "pandas_version": "2.2.0",
    }  # fmt: skip
    table = table.replace_schema_metadata({b"pandas": json.dumps(pandas_meta).encode()})
    pq.write_table(table, root / "meta" / "tasks.parquet")


def stats(values: np.ndarray) -> dict[str, list]:
    """LeRobot's per-feature normalisation statistics over every frame."""
    a = np.asarray(values, dtype=np.float64)
    if a.ndim == 1:
        a = a[:, None]
    qs = {f"q{int(q * 100):02d}": np.quantile(a, q, axis=0) for q in (0.01, 0.10, 0.5, 0.9, 0.99)}
    out = {
        "min": a.min(axis=0),
        "max": a.max(axis=0),
        "mean": a.mean(axis=0),
        "std": a.std(axis=0),
        "count": np.array([len(a)]),
        **qs,
    }
    return {k: v.tolist() for k, v in out.items()}


def write_meta(
    root: Path,
    layout: Layout,
    totals: dict[str, int],
    video_infos: dict[str, dict],
    frames: dict[str, np.ndarray],
) -> None:
    info = {
        "codebase_version": CODEBASE_VERSION,
        "robot_type": layout.robot_type,
        "total_episodes": totals["episodes"],
        "total_frames": totals["frames"],
        "total_tasks": totals["tasks"],
        "chunks_size": CHUNK_SIZE,
        "data_files_size_in_mb": 100,
        "video_files_size_in_mb": 200,
        "fps": layout.fps,
        "splits": {"train": f"0:{totals['episodes']}"},
        "data_path": DATA_PATH,
        "video_path": VIDEO_PATH,
        "features": layout.features(video_infos),
    }
    (root / "meta").mkdir(parents=True, exist_ok=True)
    (root / "meta" / "info.json").write_text(json.dumps(info, indent=4))
    feature_stats = {
        "observation.state": stats(frames["state"]),
        "action": stats(frames["action"]),
        "timestamp": stats(frames["timestamp"]),
        "frame_index": stats(frames["frame_index"]),
        "episode_index": stats(frames["episode_index"]),
        "index": stats(np.arange(len(frames["timestamp"]))),
        "task_index": stats(frames["task_index"]),
    }
    (root / "meta" / "stats.json").write_text(json.dumps(feature_stats, indent=4))
