"""haoi_envs: articulated objects, an open MANO-like hand, and Gymnasium environments.

Importing this package registers every environment id with Gymnasium, e.g.
``gymnasium.make("haoi_envs/Laptop-MANO-v0")``.
"""

import os as _os

# Offscreen rendering needs its GL backend chosen before MuJoCo is first imported: without a
# display, use EGL (works on the CPU) unless the user chose one.
if "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
    _os.environ["MUJOCO_GL"] = "egl"
    _os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

from haoi_envs.envs.registration import register_all as _register_all

__version__ = "0.1.0"

_register_all()
