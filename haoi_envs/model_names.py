"""Looking up MuJoCo model elements by name, with errors that list the valid names."""

from __future__ import annotations

from collections.abc import Iterable

import mujoco
import numpy as np

from haoi_envs.errors import InvalidChoiceError

_COUNTS = {
    mujoco.mjtObj.mjOBJ_BODY: "nbody",
    mujoco.mjtObj.mjOBJ_JOINT: "njnt",
    mujoco.mjtObj.mjOBJ_GEOM: "ngeom",
    mujoco.mjtObj.mjOBJ_SITE: "nsite",
    mujoco.mjtObj.mjOBJ_ACTUATOR: "nu",
    mujoco.mjtObj.mjOBJ_TENDON: "ntendon",
}


def name_ids(model: mujoco.MjModel, obj: mujoco.mjtObj, names: Iterable[str]) -> np.ndarray:
    """Ids of named model elements.

    Args:
        model: the compiled model.
        obj: the element kind, e.g. ``mujoco.mjtObj.mjOBJ_JOINT``.
        names: element names.

    Returns:
        (N,) int ids, in the order of ``names``.

    Raises:
        InvalidChoiceError: a name the model does not have (the message lists the valid ones).
    """
    out = []
    for n in names:
        i = mujoco.mj_name2id(model, obj, str(n))
        if i < 0:
            kind = obj.name.replace("mjOBJ_", "").lower()
            count = getattr(model, _COUNTS[obj]) if obj in _COUNTS else 0
            valid = [mujoco.mj_id2name(model, obj, k) for k in range(count)]
            raise InvalidChoiceError(f"{kind} name", str(n), [v for v in valid if v])
        out.append(i)
    return np.asarray(out, dtype=np.intp)


def joint_qpos_adr(model: mujoco.MjModel, names: Iterable[str]) -> np.ndarray:
    """(N,) qpos addresses of named hinge or slide joints."""
    return model.jnt_qposadr[name_ids(model, mujoco.mjtObj.mjOBJ_JOINT, names)].copy()
