"""Sim test helpers: tiny protocols as dicts or files, campaigns in a temp SQLite store."""

from __future__ import annotations

import functools
import textwrap
from pathlib import Path

import evo0_eval.backends.sim  # noqa: F401  (sets MUJOCO_GL=egl before mujoco first loads)
from tests.conftest import import_or_need, requires

import_or_need("mujoco", "the sim extra is not installed (pip install -e '.[sim]')")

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
    return (
        f"  - {{id: {scene}, title: {scene}, instruction: do {scene}, trials: {trials}, "
        f"score: {score}, sim: {{scene: {scene}}}}}\n"
    )


def write_protocol(
    tmp_path: Path, scenes=SCENES, trials: int = 1, extra: str = "", name: str = "p.yaml"
) -> Path:
    text = TASKS_YAML + "".join(task_yaml(s, trials) for s in scenes) + textwrap.dedent(extra)
    path = tmp_path / name
    path.write_text(text)
    return path


def new_campaign(tmp_path: Path, protocol_path: Path, db: str = "t.db", seed: int | None = None):
    from evo0_eval.protocol.loader import load_protocol
    from evo0_eval.store.schema.db import open_store
    from evo0_eval.store.writes import lifecycle

    loaded = load_protocol(protocol_path)
    store = open_store(str(tmp_path / db))
    with store.session() as s:
        camp = lifecycle.create_campaign(s, loaded, seed=seed, backend="sim", operator="sim")
    return store, camp.id, loaded.protocol


def outcomes(store, campaign_id: int) -> list[tuple]:
    """(task, condition, level, initial_index, policy, success, score, stages) per done trial."""
    from sqlalchemy import select

    from evo0_eval.store.schema import models as m

    with store.session() as s:
        rows = s.scalars(
            select(m.Trial).where(m.Trial.campaign_id == campaign_id, m.Trial.status == m.DONE)
        ).all()
        return sorted(
            (
                t.task,
                t.condition,
                t.level,
                t.initial_index,
                t.policy,
                t.outcome.success,
                t.outcome.score,
                tuple(st.passed for st in t.outcome.stages),
            )
            for t in rows
        )


@functools.cache
def rendering_problem() -> str | None:
    """None when headless OpenGL works, else the product's own one-line reason (the UserError
    `open_renderer` raises for every GL load failure); any other error is a real bug and
    propagates instead of turning into a skip."""
    import mujoco

    from evo0_eval.backends.sim.render import open_renderer
    from evo0_eval.errors import UserError

    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    try:
        open_renderer(model, 16, 16).close()
    except UserError as exc:
        return str(exc)
    return None


def rendering_available() -> bool:
    return rendering_problem() is None


needs_gl = requires(rendering_available(), "headless OpenGL (EGL)", rendering_problem() or "")
