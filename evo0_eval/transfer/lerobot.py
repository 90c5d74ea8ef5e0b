"""`export --dataset lerobot DIR`: the recorded episodes of campaigns as one LeRobot dataset
(format v3.0; files in `lerobot_files`).

One episode per scored trial that kept one, in (campaign, sequence) order. The task string
is the trial's instruction; the episodes metadata carries the trial's identity (campaign,
trial id, sequence, display code, cell, initial condition) and its outcome (success, ring
score, stages, tags), so a dataset row leads back to the trial and the trial to its score.
The policy is a column only for campaigns that are revealed: a blinded export (allowed
with `--allow-blinded`) has no policy column at all. Everything is written to a temporary
folder beside DIR and renamed into place, so a refused or failed export leaves nothing.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from evo0_eval.episodes import EpisodeFiles, episode_dir, read_episode
from evo0_eval.errors import UserError
from evo0_eval.transfer import lerobot_files as F

OUTCOME_COLUMNS = ("success", "ring", "stages", "tags")


@dataclass
class DatasetSummary:
    episodes: int = 0
    frames: int = 0
    tasks: int = 0
    missing: list[int] = field(default_factory=list)  # scored trials without an episode
    hidden: list[int] = field(default_factory=list)  # campaigns exported without policies


def _layout(first: EpisodeFiles, robot_type: str) -> F.Layout:
    m = first.meta
    return F.Layout(
        fps=int(m["fps"]),
        cameras=tuple(m["cameras"]),
        shapes={c: tuple(v["shape"]) for c, v in m["cameras"].items()},  # (h, w, 3)
        state_dim=int(m["state_dim"]),
        action_dim=int(m["action_dim"]),
        robot_type=robot_type,
    )


def _same_layout(layout: F.Layout, ep: EpisodeFiles, robot_type: str) -> None:
    other = _layout(ep, robot_type)
    if other != layout:
        raise UserError(
            f"trial {ep.meta['trial']}'s episode was recorded differently (fps, cameras or "
            "sizes) from the first one; export such campaigns into separate datasets",
            location=str(ep.folder),
        )


def _episode_row(index: int, ep: EpisodeFiles, row: dict, start: int, task_index: int, layout):
    n = len(ep.timestamp)
    out: dict[str, Any] = {
        "episode_index": index,
        "tasks": [ep.meta["instruction"]],
        "length": n,
        "data/chunk_index": 0,
        "data/file_index": 0,
        "dataset_from_index": start,
        "dataset_to_index": start + n,
        "meta/episodes/chunk_index": 0,
        "meta/episodes/file_index": 0,
        "task_index": task_index,
        "trial_id": row["trial"],
        "campaign_id": row["campaign"],
        "trial_seq": row["seq"],
        "display_code": row["code"],
        "cell_task": row["task"],
        "cell_condition": row["condition"],
        "cell_level": row["level"],
        "initial_condition": None if row["initial"] is None else str(row["initial"]),
        "success": None if row["success"] is None else bool(row["success"]),
        "ring": row["score"],
        "stages": None if row["stages"] is None else json.dumps(row["stages"]),
        "tags": list(row["tags"]),
        "policy": row["policy"] or None,
    }
    chunk, file = F.chunk_file(index)
    for cam in layout.cameras:
        key = layout.video_key(cam)
        out[f"videos/{key}/chunk_index"] = chunk
        out[f"videos/{key}/file_index"] = file
        out[f"videos/{key}/from_timestamp"] = 0.0
        out[f"videos/{key}/to_timestamp"] = n / layout.fps
    return out


def _schema(layout: F.Layout, with_policy: bool) -> list:
    import pyarrow as pa

    i64, f64, s = pa.int64(), pa.float64(), pa.string()
    fields = [
        ("episode_index", i64), ("tasks", pa.list_(s)), ("length", i64),
        ("data/chunk_index", i64), ("data/file_index", i64),
        ("dataset_from_index", i64), ("dataset_to_index", i64),
        ("meta/episodes/chunk_index", i64), ("meta/episodes/file_index", i64),
        ("task_index", i64), ("trial_id", i64), ("campaign_id", i64), ("trial_seq", i64),
        ("display_code", s), ("cell_task", s), ("cell_condition", s), ("cell_level", s),
        ("initial_condition", s), ("success", pa.bool_()), ("ring", f64),
        ("stages", s), ("tags", pa.list_(s)),
    ]  # fmt: skip
    if with_policy:
        fields.append(("policy", s))
    for cam in layout.cameras:
        key = layout.video_key(cam)
        fields += [
            (f"videos/{key}/chunk_index", i64),
            (f"videos/{key}/file_index", i64),
            (f"videos/{key}/from_timestamp", f64),
            (f"videos/{key}/to_timestamp", f64),
        ]
    return [pa.field(n, t) for n, t in fields]


def _prepare_target(out: Path) -> Path:
    if out.exists() and (not out.is_dir() or any(out.iterdir())):
        raise UserError(
            "already exists and is not an empty folder; name a new one", location=str(out)
        )
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(dir=out.parent, prefix=f".{out.name}.", suffix=".part"))
    except OSError as exc:
        raise UserError(f"cannot write there: {exc.strerror or exc}", location=str(out)) from None


def write_dataset(
    rows: list[dict], episodes_root: Path, out: Path, *, hidden: list[int], robot_type: str
) -> DatasetSummary:
    """`rows` are export rows (`store.reads.trial_table`, already masked for hidden
    campaigns) of scored trials; their recorded episodes under `episodes_root` become the
    dataset at `out`."""
    summary = DatasetSummary(hidden=list(hidden))
    found: list[tuple[dict, EpisodeFiles]] = []
    for row in rows:
        ep = read_episode(episode_dir(episodes_root, row["campaign"], row["seq"], row["code"]))
        if ep is None or ep.meta.get("trial") != row["trial"]:
            summary.missing.append(row["trial"])
            continue
        found.append((row, ep))
    if not found:
        raise UserError(
            f"no recorded episodes of these campaigns under {episodes_root} (record them with "
            "run --record or the protocol's record: block)",
            location="--dataset lerobot",
        )
    layout = _layout(found[0][1], robot_type)
    for _row, ep in found[1:]:
        _same_layout(layout, ep, robot_type)
    tmp = _prepare_target(out)
    try:
        _write(tmp, layout, found, summary, with_policy=not hidden)
        os.replace(tmp, out)  # onto an absent or empty folder: one rename
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return summary


def _write(root: Path, layout: F.Layout, found, summary: DatasetSummary, with_policy: bool):
    tasks: dict[str, int] = {}
    frames: dict[str, list] = {k: [] for k in ("state", "action", "timestamp", "frame_index")}
    frames |= {"episode_index": [], "task_index": []}
    episode_rows, start = [], 0
    for index, (row, ep) in enumerate(found):
        task_index = tasks.setdefault(ep.meta["instruction"], len(tasks))
        n = len(ep.timestamp)
        frames["state"].append(ep.state)
        frames["action"].append(ep.action)
        frames["timestamp"].append(np.arange(n) / layout.fps)  # exact k / fps, as LeRobot checks
        frames["frame_index"].append(np.arange(n))
        frames["episode_index"].append(np.full(n, index))
        frames["task_index"].append(np.full(n, task_index))
        erow = _episode_row(index, ep, row, start, task_index, layout)
        if not with_policy:
            erow.pop("policy")
        episode_rows.append(erow)
        for cam in layout.cameras:
            F.copy_video(ep.video(cam), root, layout.video_key(cam), index)
        start += n
    stacked = {k: np.concatenate(v) for k, v in frames.items()}
    F.write_data(root, layout, stacked)
    F.write_episodes(root, episode_rows, _schema(layout, with_policy))
    F.write_tasks(root, list(tasks))
    first = found[0][1]
    infos = {c: F.video_info(first.video(c), layout.fps) for c in layout.cameras}
    totals = {"episodes": len(found), "frames": start, "tasks": len(tasks)}
    F.write_meta(root, layout, totals, infos, stacked)
    summary.episodes, summary.frames, summary.tasks = len(found), start, len(tasks)
