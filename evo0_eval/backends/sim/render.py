"""Headless rendering (EGL by default) and per-trial MP4s of the base and wrist views.

Renderers are created only when a policy needs images or a video is recorded, so runs of
image-free policies work on machines without any OpenGL at all.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from evo0_eval.errors import UserError

CAMERAS = ("base", "wrist")
GL_PACKAGES = "libegl1 libgl1 libegl-mesa0"


def open_renderer(model, height: int, width: int):
    """A `mujoco.Renderer`, or a one-line UserError naming what to install."""
    import mujoco

    try:
        return mujoco.Renderer(model, height, width)
    except Exception as exc:  # noqa: BLE001  GL load failures surface as FatalError, RuntimeError, OSError...
        backend = os.environ.get("MUJOCO_GL", "(unset)")
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise UserError(
            f"cannot render headless with MUJOCO_GL={backend} ({first}); on Debian/Ubuntu: "
            f"apt-get install {GL_PACKAGES}; policies that need no images run without it",
            location="sim rendering",
        ) from None


class Cameras:
    """One renderer per image size, reused for every trial of a compiled model."""

    def __init__(self, model: Any) -> None:  # a compiled mujoco.MjModel
        self.model = model
        self._renderers: dict[tuple[Any, ...], Any] = {}  # mujoco.Renderer per (kind,) size

    def render(self, data, size: tuple[int, int], cameras=CAMERAS) -> dict[str, np.ndarray]:
        renderer = self._renderers.get(size)
        if renderer is None:
            renderer = self._renderers[size] = open_renderer(self.model, *size)
        out = {}
        for cam in cameras:
            renderer.update_scene(data, camera=cam)
            out[cam] = renderer.render()
        return out

    def depth(self, data, size: tuple[int, int], cameras=CAMERAS) -> dict[str, np.ndarray]:
        """Metric depth (m, float32 HxW) per camera; its own renderer, so RGB state is untouched."""
        key = ("depth", *size)
        renderer = self._renderers.get(key)
        if renderer is None:
            renderer = self._renderers[key] = open_renderer(self.model, *size)
            renderer.enable_depth_rendering()
        out = {}
        for cam in cameras:
            renderer.update_scene(data, camera=cam)
            out[cam] = renderer.render().astype(np.float32)
        return out

    def close(self) -> None:
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()


class VideoRecorder:
    """Streams base | wrist frames to a temporary MP4 while the trial runs (memory stays flat);
    `keep` moves it to its final name, `discard` deletes it."""

    def __init__(self, cameras: Cameras, size: tuple[int, int], every: int, path: Path, fps: float):
        self.cameras, self.size, self.every = cameras, size, max(1, every)
        self.path, self.fps = Path(path), fps
        self._tmp = self.path.with_suffix(".part.mp4")
        self._writer: Any = None  # imageio's writer, opened at the first frame
        self.frames = 0

    def maybe_add(self, step: int, data) -> None:
        if step % self.every:
            return
        if self._writer is None:
            import imageio.v2 as imageio

            self._tmp.parent.mkdir(parents=True, exist_ok=True)
            self._writer = imageio.get_writer(
                self._tmp,
                fps=self.fps,
                codec="libx264",
                macro_block_size=1,
                ffmpeg_log_level="error",
            )
        views = self.cameras.render(data, self.size)
        self._writer.append_data(np.concatenate([views[c] for c in CAMERAS], axis=1))
        self.frames += 1

    def _close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None

    def keep(self) -> str | None:
        self._close()
        if not self._tmp.exists():
            return None
        os.replace(self._tmp, self.path)
        return str(self.path)

    def discard(self) -> None:
        self._close()
        self._tmp.unlink(missing_ok=True)
