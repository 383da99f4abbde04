"""Retargeting inputs: raw keypoint arrays and MANO-like parameter sequences, from arrays or files.

Accepted files:

- ``.npy``: a (T, 21, 3) (or (21, 3)) array of keypoints, MANO-21 order, metres.
- ``.npz`` with key ``keypoints`` (T, 21, 3); optional ``valid`` (T,) or (T, 21) bool marks
  missing frames/keypoints (set to NaN).
- ``.npz`` with MANO-like parameters ``rot`` (T, 3), ``pose`` (T, 45), ``trans`` (T, 3) and
  optional ``shape`` (10,) or (T, 10): turned into keypoints by ``haoi_envs.hand.ManoLikeHand``
  (the keypoints are then in the frame the parameters are expressed in, normally ``"world"``).

Missing keypoints are NaN; a frame with any non-finite keypoint is invalid (held by the
retargeter).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from robots.retarget.errors import RetargetInputError

MANO_KEYS: tuple[str, ...] = ("rot", "pose", "trans")
KEYPOINTS_KEY = "keypoints"
VALID_KEY = "valid"
SUFFIXES: tuple[str, ...] = (".npy", ".npz")


def check_keypoints(keypoints: np.ndarray, what: str = "keypoints") -> np.ndarray:
    """Validates a keypoint array.

    Args:
        keypoints: (T, 21, 3) or (21, 3) keypoints, metres; NaN marks missing keypoints.
        what: how to name the array in errors.

    Returns:
        (T, 21, 3) float64 copy.

    Raises:
        RetargetInputError: on a wrong shape, a non-numeric dtype or an empty sequence.
    """
    arr = np.asarray(keypoints)
    if not np.issubdtype(arr.dtype, np.number) or np.issubdtype(arr.dtype, np.complexfloating):
        raise RetargetInputError(f"{what} must be a real numeric array, got dtype {arr.dtype}")
    if arr.ndim == 2:
        arr = arr[None]
    if arr.ndim != 3 or arr.shape[1:] != (21, 3):
        raise RetargetInputError(
            f"{what} must have shape (T, 21, 3) or (21, 3) (MANO-21 keypoints, metres), "
            f"got {np.shape(keypoints)}"
        )
    if arr.shape[0] == 0:
        raise RetargetInputError(f"{what} is an empty sequence (T = 0)")
    return arr.astype(np.float64)


def _check_param(name: str, value: np.ndarray, width: int, frames: int | None) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None]
    if arr.ndim != 2 or arr.shape[1] != width or (frames is not None and arr.shape[0] != frames):
        want = f"({frames if frames is not None else 'T'}, {width})"
        raise RetargetInputError(
            f"MANO parameter {name!r} must have shape {want}, got {np.shape(value)}"
        )
    return arr


def mano_keypoints(
    rot: np.ndarray, pose: np.ndarray, trans: np.ndarray, shape: np.ndarray | None = None
) -> np.ndarray:
    """Keypoints of a MANO-like parameter sequence, through ``haoi_envs.hand.forward_numpy``.

    Args:
        rot: (T, 3) global axis-angle, radians.
        pose: (T, 45) axis-angle of MANO joints 1..15, radians.
        trans: (T, 3) wrist position, metres.
        shape: (10,) or (T, 10) shape coefficients, or None (mean shape).

    Returns:
        (T, 21, 3) keypoints, MANO-21 order, metres (NaN where a parameter is non-finite).

    Raises:
        RetargetInputError: on wrong shapes, or if ``haoi_envs.hand`` is unavailable.
    """
    trans = _check_param("trans", trans, 3, None)
    frames = trans.shape[0]
    rot = _check_param("rot", rot, 3, frames)
    pose = _check_param("pose", pose, 45, frames)
    if shape is not None:
        shape = np.asarray(shape, dtype=np.float64)
        if shape.shape != (10,) and shape.shape != (frames, 10):
            raise RetargetInputError(
                f"MANO parameter 'shape' must have shape (10,) or ({frames}, 10), got {shape.shape}"
            )
    try:
        from haoi_envs.hand import forward_numpy
    except ImportError as exc:
        raise RetargetInputError(
            f"MANO-like parameters need haoi_envs.hand.forward_numpy, which is unavailable "
            f"({exc}); give 21x3 keypoints instead"
        ) from exc
    bad = ~(np.isfinite(rot).all(1) & np.isfinite(pose).all(1) & np.isfinite(trans).all(1))
    clean = [np.where(bad[:, None], 0.0, a) for a in (rot, pose, trans)]
    out = forward_numpy(*clean, shape=shape)
    kp = np.asarray(out["keypoints"], dtype=np.float64).reshape(frames, 21, 3)
    kp[bad] = np.nan
    return kp


def load_input(path: str | os.PathLike) -> tuple[np.ndarray, str]:
    """Reads a keypoint or MANO-parameter file (see the module docstring).

    Args:
        path: ``.npy`` or ``.npz`` file.

    Returns:
        ``(keypoints (T, 21, 3) metres, kind)`` with kind ``"keypoints"`` or ``"mano"``.

    Raises:
        RetargetInputError: if the file is missing, has another suffix, lacks the keys or holds
            arrays of the wrong shape.
    """
    path = Path(path)
    if path.suffix not in SUFFIXES:
        raise RetargetInputError(
            f"retarget input {str(path)!r}: unknown file type {path.suffix!r}; valid: "
            f"{', '.join(SUFFIXES)}"
        )
    if not path.is_file():
        raise RetargetInputError(f"retarget input {str(path)!r} does not exist")
    try:
        if path.suffix == ".npy":
            return check_keypoints(np.load(path, allow_pickle=False), str(path)), "keypoints"
        with np.load(path, allow_pickle=False) as z:
            files = set(z.files)
            if KEYPOINTS_KEY in files:
                kp = check_keypoints(z[KEYPOINTS_KEY], f"{path}[{KEYPOINTS_KEY!r}]")
                if VALID_KEY in files:
                    kp = _apply_valid(kp, z[VALID_KEY], path)
                return kp, "keypoints"
            if set(MANO_KEYS) <= files:
                shape = z["shape"] if "shape" in files else None
                return mano_keypoints(z["rot"], z["pose"], z["trans"], shape), "mano"
    except (OSError, ValueError) as exc:
        raise RetargetInputError(f"cannot read retarget input {str(path)!r}: {exc}") from exc
    raise RetargetInputError(
        f"{str(path)!r} holds keys {sorted(files)}; expected {KEYPOINTS_KEY!r} (T, 21, 3) or the "
        f"MANO-like parameters {', '.join(MANO_KEYS)} (and optional 'shape')"
    )


def _apply_valid(kp: np.ndarray, valid: np.ndarray, path: Path) -> np.ndarray:
    valid = np.asarray(valid).astype(bool)
    if valid.shape == (kp.shape[0],):
        valid = np.repeat(valid[:, None], 21, axis=1)
    if valid.shape != kp.shape[:2]:
        raise RetargetInputError(
            f"{str(path)!r}: {VALID_KEY!r} must have shape ({kp.shape[0]},) or "
            f"({kp.shape[0]}, 21), got {valid.shape}"
        )
    kp = kp.copy()
    kp[~valid] = np.nan
    return kp
