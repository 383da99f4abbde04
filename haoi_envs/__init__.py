"""haoi_envs: articulated objects, an open MANO-like hand, and Gymnasium environments.

Importing this package registers every environment id with Gymnasium, e.g.
``gymnasium.make("haoi_envs/Laptop-MANO-v0")``.
"""

from haoi_envs.envs.registration import register_all as _register_all

__version__ = "0.1.0"

_register_all()
