"""Sim test helpers: tiny protocols as dicts or files, campaigns in a temp SQLite store."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest

import evo0_eval.backends.sim  # noqa: F401  (sets MUJOCO_GL=egl before mujoco first loads)

pytest.importorskip("mujoco")

SCENES = ("centering", "peg_in_hole", "middle_bottle", "can_shelf", "transparent", "can_frontal")

TASKS_YAML = """\
name: simtest
version: "1"
seed: 11
policies: {baseline: pi0, compare: [evo0]}
failure_tags: [no_grasp, timeout]
sim:
  policies: {pi0: "scripted:noisy?lateral_mm=3&depth_mm=12&seed=1", evo0: "scripted:oracle"}
tasks:
"""


def task_yaml(scene: str, trials: int) -> str:
    score = "{kind: rings, max: 5}" if scene == "centering" else "{kind: binary}"
    return (f"  - {{id: {scene}, title: {scene}, instruction: do {scene}, trials: {trials}, "
            f"score: {score}, sim: {{scene: {scene}}}}}\n")


def write_protocol(tmp_path: Path, scenes=SCENES, trials: int = 1, extra: str = "",
                   name: str = "p.yaml") -> Path:
    text = TASKS_YAML + "".join(task_yaml(s, trials) for s in scenes) + textwrap.dedent(extra)
    path = tmp_path / name
    path.write_text(text)
    return path


def new_campaign(tmp_path: Path, protocol_path: Path, db: str = "t.db", seed: int | None = None):
    from evo0_eval.protocol.loader import load_protocol
    from evo0_eval.store import repo
    from evo0_eval.store.db import open_store

    loaded = load_protocol(protocol_path)
    store = open_store(str(tmp_path / db))
    with store.session() as s:
        camp = repo.create_campaign(s, loaded, seed=seed, backend="sim", operator="sim")
    return store, camp.id, loaded.protocol


def outcomes(store, campaign_id: int) -> list[tuple]:
    """(task, condition, level, initial_index, policy, success, score, stages) per done trial."""
    from sqlalchemy import select

    from evo0_eval.store import models as m

    with store.session() as s:
        rows = s.scalars(select(m.Trial).where(m.Trial.campaign_id == campaign_id,
                                               m.Trial.status == m.DONE)).all()
        return sorted((t.task, t.condition, t.level, t.initial_index, t.policy,
                       t.outcome.success, t.outcome.score,
                       tuple(st.passed for st in t.outcome.stages)) for t in rows)


def rendering_available() -> bool:
    import mujoco

    try:
        m = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
        mujoco.Renderer(m, 16, 16).close()
        return True
    except Exception:
        return False


needs_gl = pytest.mark.skipif(not rendering_available(),
                              reason="no headless OpenGL (apt-get install libegl1 libgl1 libegl-mesa0)")
