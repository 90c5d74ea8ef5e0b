"""The exported dataset read by the real LeRobot libraries, not a hand-written reader:
`ledataset.LeRobotDataset` (the lerobot-dataset package) loads it in its own interpreter
(.venv-dataset/, made by scripts/install.sh: its pins differ from ours), and
`lerobot-doctor check` finds no failure. Here the other interpreter is what is tested, so
it runs as a subprocess."""

from __future__ import annotations

import json
import os
import sqlite3
import subprocess
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import cli, import_or_need, needs
from tests.episodes.conftest import write

ROOT = Path(__file__).resolve().parents[2]
ENV = Path(os.environ.get("EVO0_EVAL_DATASET_ENV", ROOT / ".venv-dataset")) / "bin"  # or another
if not (ENV / "python").exists() or not (ENV / "lerobot-doctor").exists():
    needs("the LeRobot readers", f"{ENV.parent} is missing (bash scripts/install.sh makes it)")
import_or_need("mujoco", "the sim extra is not installed (pip install -e '.[sim]')")
import_or_need("pyarrow", "pyarrow is the dataset extra's (pip install -e '.[dataset]')")

pytestmark = [pytest.mark.sim, pytest.mark.slow]


def _readers_env() -> dict:
    # offline: a local root must never send ledataset or the doctor to the hub
    return {**os.environ, "HF_HUB_OFFLINE": "1", "HF_DATASETS_OFFLINE": "1"}


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("lerobot")
    path = write(tmp, "record: {cameras: [base, wrist], fps: 10}\n")
    r = cli(
        "run",
        str(path),
        "--backend",
        "sim",
        "--db",
        str(tmp / "t.db"),
        "--record-dir",
        str(tmp / "eps"),
    )
    assert r.returncode == 0, r.stderr
    out = tmp / "ds"
    r = cli(
        "export", str(out), "--dataset", "lerobot", "--db", str(tmp / "t.db"),
        "--episodes-dir", str(tmp / "eps"),
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    return tmp, out


def test_ledataset_loads_frames_fps_shapes_actions_and_the_trial_mapping(exported):
    from evo0_eval.episodes import episode_dir, read_episode

    tmp, out = exported
    res = subprocess.run(
        [str(ENV / "python"), str(Path(__file__).with_name("lerobot_reader.py")), str(out)],
        capture_output=True,
        text=True,
        env=_readers_env(),
        timeout=600,
    )
    assert res.returncode == 0, res.stderr[-3000:]
    got = json.loads(res.stdout.strip().splitlines()[-1])
    trials = (
        sqlite3.connect(tmp / "t.db")
        .execute("select id, seq, code, score from trials order by seq")
        .fetchall()
    )
    recorded = [
        read_episode(episode_dir(tmp / "eps", 1, seq, code)) for _i, seq, code, _s in trials
    ]
    assert got["fps"] == 10 and got["num_episodes"] == len(trials) == 2
    assert got["num_frames"] == sum(len(e.timestamp) for e in recorded)
    assert got["camera_keys"] == ["observation.images.base", "observation.images.wrist"]
    all_actions = np.concatenate([e.action for e in recorded])
    assert got["action_sum"] == pytest.approx(float(all_actions.sum()), rel=1e-5)
    for ep, (tid, _seq, code, score), rec in zip(got["episodes"], trials, recorded):
        assert (ep["trial_id"], ep["display_code"], ep["ring"]) == (tid, code, score)
        assert ep["length"] == len(rec.timestamp)
        assert ep["task"] == "center the gripper over the ring"
        assert ep["image_shapes"] == {k: [3, 224, 224] for k in got["camera_keys"]}  # C, H, W
        assert all(0.0 < m < 1.0 for m in ep["last_image_mean"].values())  # decoded pixels
        assert ep["first_action"] == pytest.approx(rec.action[0].tolist(), abs=1e-6)
        assert ep["last_action"] == pytest.approx(rec.action[-1].tolist(), abs=1e-6)
        assert np.allclose(ep["actions"], rec.action, atol=1e-6)  # every row, in order
        assert ep["frame_index"] == list(range(len(rec.timestamp)))
        assert ep["last_timestamp"] == pytest.approx((len(rec.timestamp) - 1) / 10)
        assert ep["episode_of_rows"] == [ep["episode_index"]]


def test_lerobot_doctor_finds_no_failure(exported):
    _tmp, out = exported
    res = subprocess.run(
        [str(ENV / "lerobot-doctor"), "check", str(out), "--json"],
        capture_output=True,
        text=True,
        env=_readers_env(),
        timeout=600,
    )
    report = json.loads(res.stdout[res.stdout.index("{") :])
    fails = [
        (c.get("name"), m.get("message"))
        for c in report.get("results", report.get("checks", []))
        for m in c.get("messages", [])
        if m.get("severity") == "FAIL"
    ]
    assert not fails, fails
    assert res.returncode == 0, res.stderr[-2000:]
