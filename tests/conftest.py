"""Shared fixtures: offscreen rendering without a display, and quiet third-party warnings."""

import os
import warnings

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
warnings.filterwarnings("ignore", message=".*Adroit.*")
