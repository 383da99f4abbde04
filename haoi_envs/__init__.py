"""haoi_envs: articulated objects, an open MANO-like hand, and Gymnasium environments.

Importing this package registers every environment id with Gymnasium, e.g.
``gymnasium.make("haoi_envs/Laptop-MANO-v0")``.
"""

from haoi_envs.gl_backend import ensure_gl_backend as _ensure_gl_backend

# The GL backend must be chosen before MuJoCo first renders: EGL when there is no display.
_ensure_gl_backend()

from haoi_envs.envs.registration import register_all as _register_all  # noqa: E402

__version__ = "0.1.0"

_register_all()
