"""Run by the LeRobot readers' own interpreter (.venv-dataset, scripts/install.sh), never
imported by the suite: loads DIR with ledataset's LeRobotDataset and prints what it read as
one JSON object (the test compares it with the store and the recorded episodes)."""

from __future__ import annotations

import json
import sys


def main(root: str) -> None:
    import numpy as np
    from ledataset.datasets.lerobot_dataset import LeRobotDataset

    ds = LeRobotDataset("evo0-eval/export", root=root)  # its default decoder (torchcodec)
    episodes = []
    for e in range(ds.meta.total_episodes):
        ep = ds.meta.episodes[e]
        start, stop = ep["dataset_from_index"], ep["dataset_to_index"]
        first, last = ds[start], ds[stop - 1]
        episodes.append(
            {
                "episode_index": ep["episode_index"],
                "trial_id": ep["trial_id"],
                "display_code": ep["display_code"],
                "length": ep["length"],
                "ring": ep["ring"],
                "tags": list(ep["tags"]),
                "task": first["task"],
                "image_shapes": {k: list(first[k].shape) for k in ds.meta.camera_keys},
                "last_image_mean": {k: float(last[k].mean()) for k in ds.meta.camera_keys},
                "first_action": first["action"].tolist(),
                "last_action": last["action"].tolist(),
                "actions": [ds[i]["action"].tolist() for i in range(start, stop)],
                "frame_index": [int(ds[i]["frame_index"]) for i in range(start, stop)],
                "last_timestamp": float(last["timestamp"]),
                "episode_of_rows": sorted({int(ds[i]["episode_index"]) for i in (start, stop - 1)}),
            }
        )
    actions = np.stack([ds.hf_dataset[i]["action"].numpy() for i in range(len(ds.hf_dataset))])
    print(
        json.dumps(
            {
                "num_frames": ds.num_frames,
                "num_episodes": ds.num_episodes,
                "fps": ds.fps,
                "camera_keys": ds.meta.camera_keys,
                "action_sum": float(actions.sum()),
                "episodes": episodes,
            }
        )
    )


if __name__ == "__main__":
    main(sys.argv[1])
