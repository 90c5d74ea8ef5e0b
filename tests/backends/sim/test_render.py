"""Rendering: policies that want images get both cameras; MP4s per trial; a clear one-line
error without OpenGL, and image-free runs that never touch OpenGL."""

from __future__ import annotations

import io

import mujoco
import numpy as np
import pytest
from rich.console import Console

from evo0_eval.backends.sim.runner import run_sim_campaign
from evo0_eval.errors import UserError
from evo0_eval.policies import registry
from evo0_eval.policies.base import Policy
from tests.backends.sim.conftest import needs_gl, new_campaign, write_protocol

pytestmark = pytest.mark.sim


class _Looker(Policy):
    """A stand-in for a real model: sees images, no privileged poses, holds still."""

    needs_images = True
    seen: list = []

    def __init__(self, uri):
        self.uri = uri

    def act(self, observation):
        type(self).seen.append(
            (observation.privileged, {k: (v.shape, v.dtype) for k, v in observation.images.items()})
        )
        return np.asarray(observation.state, float)


def _register():
    if "looker" not in registry.schemes():
        registry.register_scheme("looker", _Looker)


def _run(tmp_path, bindings, video="none", db="r.db", trials=1):
    path = write_protocol(tmp_path, ("can_frontal",), trials=trials)
    store, cid, protocol = new_campaign(tmp_path, path, db=db)
    summary = run_sim_campaign(
        store,
        cid,
        protocol,
        bindings=bindings,
        video=video,
        video_dir=tmp_path / "videos",
        console=Console(file=io.StringIO()),
    )
    return store, summary


@needs_gl
def test_image_policies_get_both_cameras_and_no_privileged_poses(tmp_path):
    _register()
    _Looker.seen = []
    _, summary = _run(tmp_path, {"pi0": "looker:x", "evo0": "scripted:oracle"})
    assert summary.done == 2 and _Looker.seen
    priv, images = _Looker.seen[0]
    assert priv is None
    assert images == {"base": ((224, 224, 3), np.uint8), "wrist": ((224, 224, 3), np.uint8)}


@pytest.mark.slow
@needs_gl
def test_failure_videos_are_written_and_stored_as_artifacts(tmp_path):
    import imageio.v2 as imageio
    from sqlalchemy import select

    from evo0_eval.store.schema import models as m

    store, summary = _run(
        tmp_path,
        {"pi0": "scripted:faulty?mode=raise&after=1000", "evo0": "scripted:oracle"},
        video="failures",
        trials=1,
    )
    with store.session() as s:
        trials = {t.policy: t for t in s.scalars(select(m.Trial))}
    assert trials["evo0"].artifact is None  # full marks: no video under --video failures
    path = trials["pi0"].artifact  # stood still until the time limit: a failure
    assert path and summary.videos == [path]
    reader = imageio.get_reader(path)
    assert reader.get_data(0).shape == (240, 640, 3)
    assert reader.count_frames() > 10
    assert not list((tmp_path / "videos").glob("*.part.mp4"))


def test_missing_opengl_is_one_line_naming_packages(tmp_path, monkeypatch):
    _register()

    def broken(*a, **k):
        raise mujoco.FatalError("gladLoadGL error")

    monkeypatch.setattr(mujoco, "Renderer", broken)
    with pytest.raises(UserError) as err:
        _run(tmp_path, {"pi0": "looker:x", "evo0": "scripted:oracle"}, db="a.db")
    text = str(err.value)
    assert "\n" not in text and "apt-get install libegl1 libgl1 libegl-mesa0" in text
    _, summary = _run(tmp_path, {"pi0": "scripted:oracle", "evo0": "scripted:oracle"}, db="b.db")
    assert summary.done == 2  # no images needed: no OpenGL needed
