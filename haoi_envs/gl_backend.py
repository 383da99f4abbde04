"""Choosing MuJoCo's OpenGL backend; imports nothing heavy, so it can run before MuJoCo loads."""

from __future__ import annotations

import os


def ensure_gl_backend() -> None:
    """Selects EGL for offscreen rendering unless the user chose a backend or has a display.

    MuJoCo reads ``MUJOCO_GL`` when it first creates a GL context; EGL renders on the CPU
    without a display.
    """
    if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
        os.environ["MUJOCO_GL"] = "egl"
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
