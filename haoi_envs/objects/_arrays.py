"""Small helpers that turn user input into read-only float arrays for the frozen specs."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from haoi_envs.errors import InvalidArgumentError


def frozen_vector(value: ArrayLike, length: int, what: str) -> np.ndarray:
    """A read-only float64 copy of ``value``, checked to have shape ``(length,)`` and be finite.

    Raises:
        InvalidArgumentError: wrong shape or non-finite entries.
    """
    arr = np.array(value, dtype=np.float64).reshape(-1)
    if arr.shape != (length,) or not np.all(np.isfinite(arr)):
        raise InvalidArgumentError(f"{what} must be {length} finite numbers, got {value!r}")
    arr.flags.writeable = False
    return arr


def frozen_unit(value: ArrayLike, what: str) -> np.ndarray:
    """A read-only unit 3-vector: ``value`` normalised.

    Raises:
        InvalidArgumentError: not 3 finite numbers, or (near) zero length.
    """
    arr = np.array(frozen_vector(value, 3, what))
    n = float(np.linalg.norm(arr))
    if n < 1e-9:
        raise InvalidArgumentError(f"{what} must be a non-zero 3-vector, got {value!r}")
    arr /= n
    arr.flags.writeable = False
    return arr


def frozen_quat(value: ArrayLike, what: str) -> np.ndarray:
    """A read-only unit quaternion ``(w, x, y, z)``."""
    arr = np.array(frozen_vector(value, 4, what))
    n = float(np.linalg.norm(arr))
    if n < 1e-9:
        raise InvalidArgumentError(f"{what} must be a non-zero quaternion, got {value!r}")
    arr /= n
    arr.flags.writeable = False
    return arr
