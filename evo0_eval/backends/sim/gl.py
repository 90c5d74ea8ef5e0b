"""Which OpenGL MuJoCo renders with. The variable is read once, when `mujoco` is first
imported, so whoever is about to import it calls `ensure_gl_backend()` first; nothing sets it
as a side effect of importing this package."""

from __future__ import annotations

import os


def ensure_gl_backend(default: str = "egl") -> str:
    """Headless EGL unless the user chose a backend (`MUJOCO_GL=osmesa|glfw`); returns it."""
    return os.environ.setdefault("MUJOCO_GL", default)
