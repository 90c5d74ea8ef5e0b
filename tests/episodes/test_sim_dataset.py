"""`run --record` on the sim, then `export --dataset lerobot DIR`: the v3.0 layout, the
episode <-> trial mapping, outcome fields, and blinding (no policy anywhere while hidden)."""

from __future__ import annotations

import json
import sqlite3

import pytest

from tests.conftest import cli, import_or_need
from tests.episodes.conftest import write

import_or_need("mujoco", "the sim extra is not installed (pip install -e '.[sim]')")
pq = import_or_need(
    "pyarrow.parquet", "pyarrow is the dataset extra's (pip install -e '.[dataset]')"
)
import_or_need("av", "PyAV is the dataset extra's (pip install -e '.[dataset]')")

pytestmark = [pytest.mark.sim, pytest.mark.slow]  # a sim campaign each: the slow lane


def _run(tmp_path, *extra, protocol=None):
    path = protocol or write(tmp_path)
    r = cli(
        "run", str(path), "--backend", "sim", "--db", str(tmp_path / "t.db"),
        "--record-dir", str(tmp_path / "eps"), *extra,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    return sqlite3.connect(tmp_path / "t.db")


def _export(tmp_path, out, *extra):
    return cli(
        "export", str(out), "--dataset", "lerobot", "--db", str(tmp_path / "t.db"),
        "--episodes-dir", str(tmp_path / "eps"), *extra,
    )  # fmt: skip


def test_recorded_sim_campaign_exports_as_a_lerobot_v3_dataset(tmp_path):
    con = _run(tmp_path, "--record")
    trials = con.execute("select id, seq, code, policy, artifact, score from trials order by seq")
    trials = trials.fetchall()
    assert len(trials) == 2 and all(t[4] and t[4].endswith("base.mp4") for t in trials)
    out = tmp_path / "ds"
    r = _export(tmp_path, out)
    assert r.returncode == 0, r.stderr
    assert "wrote 2 episodes" in r.stderr
    info = json.loads((out / "meta" / "info.json").read_text())
    assert info["codebase_version"] == "v3.0" and info["fps"] == 10
    assert info["total_episodes"] == 2 and info["total_tasks"] == 1
    assert info["features"]["observation.images.base"]["shape"] == [224, 224, 3]
    assert info["features"]["action"]["shape"] == [5]
    eps = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet").to_pylist()
    assert [e["trial_id"] for e in eps] == [t[0] for t in trials]  # episode index <-> trial
    assert [e["display_code"] for e in eps] == [t[2] for t in trials]
    assert [e["policy"] for e in eps] == [t[3] for t in trials]  # finished: revealed
    assert [e["ring"] for e in eps] == [t[5] for t in trials]
    assert eps[0]["tasks"] == ["center the gripper over the ring"]
    data = pq.read_table(out / "data/chunk-000/file-000.parquet")
    assert data.num_rows == info["total_frames"] == sum(e["length"] for e in eps)
    assert eps[1]["dataset_from_index"] == eps[0]["length"]
    for e in eps:
        for cam in ("base", "wrist"):
            assert (
                out / f"videos/observation.images.{cam}/chunk-000/file-{e['episode_index']:03d}.mp4"
            ).is_file()
    again = _export(tmp_path, out)
    assert again.returncode == 1 and "already exists" in again.stderr
    amended = cli(
        "amend", str(trials[0][0]), "--reason", "r", "--notes", "n", "--db", str(tmp_path / "t.db")
    )
    assert amended.returncode == 0, amended.stderr
    assert f"Video: {trials[0][4]}" in amended.stdout  # amend shows the episode's video
    rep = cli(
        "report", "--format", "html", "--out", str(tmp_path / "rep"), "--db", str(tmp_path / "t.db")
    )
    assert rep.returncode == 0, rep.stderr
    html = next((tmp_path / "rep").glob("*.html")).read_text()
    assert all(t[4] in html for t in trials)  # each trial links its episode's video


def test_blinded_unfinished_campaign_is_refused_unless_allowed_and_then_has_no_policy(tmp_path):
    path = write(tmp_path, "record: {cameras: [wrist], fps: 5}\n")
    con = _run(tmp_path, protocol=path)
    con.execute("update trials set status='pending', outcome_id=null where seq = 1")
    con.execute("update campaigns set finished_at=null")
    con.commit()  # one trial left: the campaign is unfinished, so hidden
    meta = json.loads(next((tmp_path / "eps").glob("c1/t0000_*/episode.json")).read_text())
    assert "policy" not in meta and meta["cameras"].keys() == {"wrist"} and meta["fps"] == 5
    out = tmp_path / "ds"
    refused = _export(tmp_path, out)
    assert refused.returncode == 1 and "blinded and unfinished" in refused.stderr
    assert "--allow-blinded" in refused.stderr and not out.exists()
    r = _export(tmp_path, out, "--allow-blinded")
    assert r.returncode == 0, r.stderr
    eps = pq.read_table(out / "meta/episodes/chunk-000/file-000.parquet")
    assert "policy" not in eps.column_names and eps.num_rows == 1
    text = b"".join(p.read_bytes() for p in out.rglob("*") if p.suffix in (".json", ".parquet"))
    assert b"pi0" not in text and b"evo0" not in text and b"scripted" not in text


def test_no_recorded_episodes_is_one_line_and_writes_nothing(tmp_path):
    _run(tmp_path)
    out = tmp_path / "ds"
    r = _export(tmp_path, out)
    assert r.returncode == 1 and "no recorded episodes" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and not out.exists()
    assert not list(tmp_path.glob(".ds.*"))
