"""Training frames for the closed-loop perception models, sampled across each demo episode.

A policy that re-perceives every `replan_steps` control steps looks at frames the step-0
models never saw: the gripper in view, the object lifted or already on its target. So the
model is trained on frames every `stride` steps of each episode (step 0 always included),
each labelled with what the controller needs *then*:

- pick x, y, z: the pick object's position at that step (on the table, in the gripper or
  placed), from the recorded `object_pos`;
- grasp_z: that z plus the episode's step-0 grasp offset (`labels[3] - labels[2]`);
- place x, y, z: the episode's place target (it does not move).

`stride=0` keeps step 0 only (the perceive-once models of before).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from evo0_eval.errors import UserError


def frame_labels(z, steps: np.ndarray) -> np.ndarray:
    """(len(steps), 7) labels for these steps of one episode (see the module docstring)."""
    first = np.asarray(z["labels"], np.float32)
    objects = np.asarray(z["object_pos"], np.float32)  # (T, K, 3)
    pick = int(np.argmin(np.linalg.norm(objects[0] - first[:3], axis=1)))
    pos = objects[steps, pick]
    grasp = pos[:, 2:3] + (first[3] - first[2])
    place = np.broadcast_to(first[4:7], (len(steps), 3))
    return np.concatenate([pos, grasp, place], 1).astype(np.float32)


def load_frames(directory: Path, stride: int = 5) -> dict[str, Any]:
    """Base RGB, depth and labels of the sampled frames of every episode in a demo
    directory, with each frame's episode number and step, and the camera's vertical fov."""
    directory = Path(directory)
    files = sorted(directory.glob("episode_*.npz"))
    if not files:
        raise UserError(f"no episode_*.npz files in {directory}", location=str(directory))
    if stride < 0:
        raise UserError("--frame-stride must be >= 0", location="--frame-stride")
    rgb, depth, labels, episode, step, fovy = [], [], [], [], [], set()
    for i, f in enumerate(files):
        with np.load(f) as z:
            t = len(z["state"])
            steps = np.arange(0, t, stride) if stride else np.array([0])
            rgb.append(z["base_rgb"][steps])
            depth.append(z["base_depth"][steps].astype(np.float32))
            labels.append(frame_labels(z, steps))
            episode.append(np.full(len(steps), i))
            step.append(steps)
            fovy.add(float(z["base_fovy_deg"]))
    if len(fovy) != 1:
        raise UserError(f"demos in {directory} mix camera fields of view {sorted(fovy)}")
    return {
        "rgb": np.concatenate(rgb),
        "depth": np.concatenate(depth),
        "labels": np.concatenate(labels),
        "episode": np.concatenate(episode),
        "step": np.concatenate(step),
        "episodes": len(files),
        "fovy_deg": fovy.pop(),
    }
