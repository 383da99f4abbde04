"""Retargeting inputs: raw keypoint arrays and MANO-like parameter sequences, from arrays or files.

Accepted files:

- ``.npy``: a (T, 21, 3) (or (21, 3)) array of keypoints, MANO-21 order, metres.
- ``.npz`` with key ``keypoints`` (T, 21, 3); optional ``valid`` (T,) or (T, 21) bool marks
  missing frames/keypoints (set to NaN).
- ``.npz`` with MANO-like parameters ``rot`` (T, 3), ``pose`` (T, 45), ``trans`` (T, 3) and
  optional ``shape`` (10,) or (T, 10): turned into keypoints by ``haoi_envs.hand.ManoLikeHand``
  (the keypoints are then in the frame the parameters are expressed in, normally ``"world"``).
- ``.npz`` with a HAOI-Lang sequence's keys (``haoi_envs.data.schema``): ``hand_rot``,
  ``hand_pose``, ``hand_trans`` and optional ``hand_shape``, read as the MANO-like parameters
  above (e.g. ``numpy.savez(f, **record.arrays)``; its ``keypoints`` are used where present).

A sequence of a HAOI-Lang dataset directory is read by :func:`load_dataset_sequence` (``haoi
retarget DATA --index i OUT``); its frame is the object's, z up: ``"world"``.

Missing keypoints are NaN; a frame with any non-finite keypoint is invalid (held by the
retargeter). Keypoints whose bone lengths or distances are implausible for a hand in metres
(e.g. millimetres) are refused, naming the likely unit (:func:`check_units`).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from robots.retarget.errors import RetargetInputError
from robots.retarget.scale import bone_lengths

MANO_KEYS: tuple[str, ...] = ("rot", "pose", "trans")
DATASET_KEYS: dict[str, str] = {
    "rot": "hand_rot", "pose": "hand_pose", "trans": "hand_trans", "shape": "hand_shape"
}  # fmt: skip
"""The keys of a HAOI-Lang sequence's MANO-like parameters, by the names used here."""
KEYPOINTS_KEY = "keypoints"
VALID_KEY = "valid"
SUFFIXES: tuple[str, ...] = (".npy", ".npz")
MAGIC: dict[str, tuple[bytes, ...]] = {
    ".npy": (b"\x93NUMPY",),
    ".npz": (b"PK\x03\x04", b"PK\x05\x06"),  # a zip archive (an empty one ends at once)
}
"""The bytes each file type starts with."""
BONE_LENGTH_RANGE_M: tuple[float, float] = (0.005, 0.2)
"""Plausible median bone length of a hand, metres (a human's is 0.02-0.05)."""
MAX_DISTANCE_M = 50.0
"""Keypoints farther than this from the origin, metres, are taken as another unit."""
_UNITS: tuple[tuple[str, float], ...] = (("millimetres", 1e3), ("centimetres", 1e2))


def check_keypoints(keypoints: np.ndarray, what: str = "keypoints") -> np.ndarray:
    """Validates a keypoint array.

    Args:
        keypoints: (T, 21, 3) or (21, 3) keypoints, metres; NaN marks missing keypoints.
        what: how to name the array in errors.

    Returns:
        (T, 21, 3) float64 copy.

    Raises:
        RetargetInputError: on a wrong shape, a non-numeric dtype, an empty sequence or
            magnitudes implausible in metres (:func:`check_units`).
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
    arr = arr.astype(np.float64)
    check_units(arr, what)
    return arr


def _likely_unit(median_m: float) -> str:
    """How a median bone length that is implausible in metres reads in another unit."""
    lo, hi = BONE_LENGTH_RANGE_M
    for name, per_metre in _UNITS:
        if lo * per_metre <= median_m <= hi * per_metre:
            return f"they look like {name}: divide by {per_metre:g} to give metres"
    return "give them in metres"


def check_units(keypoints: np.ndarray, what: str = "keypoints") -> None:
    """Refuses keypoints whose magnitudes are implausible for a hand in metres.

    The median bone length (wrist to knuckles and along each finger) must be within
    :data:`BONE_LENGTH_RANGE_M` and no keypoint farther than :data:`MAX_DISTANCE_M` from the
    origin. Millimetres would otherwise be taken silently, the scale calibrated to about 0.001.
    Missing (non-finite) keypoints are ignored; a sequence without any passes (the retargeter
    then refuses it for having no valid frame).

    Args:
        keypoints: (T, 21, 3) keypoints.
        what: how to name the array in errors.

    Raises:
        RetargetInputError: the magnitudes, with the likely unit.
    """
    lengths = bone_lengths(keypoints)
    lengths = lengths[np.isfinite(lengths)]
    if lengths.size == 0:
        return
    median = float(np.median(lengths))
    lo, hi = BONE_LENGTH_RANGE_M
    if not lo <= median <= hi:
        raise RetargetInputError(
            f"{what}: the median bone length is {median:.4g}, but a hand's is {lo:g}-{hi:g} m "
            f"(keypoints are metres); {_likely_unit(median)}"
        )
    finite = np.abs(keypoints[np.isfinite(keypoints)])
    far = float(finite.max()) if finite.size else 0.0
    if far > MAX_DISTANCE_M:
        raise RetargetInputError(
            f"{what}: keypoints lie up to {far:.4g} from the origin, more than {MAX_DISTANCE_M:g} "
            "m (keypoints are metres); the positions (or MANO 'trans') look like millimetres: "
            "divide them by 1000 to give metres"
        )


def check_file_type(path: Path) -> None:
    """Refuses a file whose first bytes are not those of its suffix's type (:data:`MAGIC`).

    Raises:
        RetargetInputError: e.g. a text file renamed ``.npy``, or an unreadable file.
    """
    magic = MAGIC[path.suffix]
    try:
        with open(path, "rb") as f:
            head = f.read(max(len(m) for m in magic))
    except OSError as exc:
        raise RetargetInputError(f"cannot read retarget input {str(path)!r}: {exc}") from None
    if not any(head.startswith(m) for m in magic):
        npy = path.suffix == ".npy"
        kind = "a NumPy .npy array" if npy else "a NumPy .npz archive"
        if not head:
            found = "it is empty"
        elif all(32 <= b < 127 or b in (9, 10, 13) for b in head):
            found = f"it starts with the text {head.decode('ascii')!r} (a text file renamed?)"
        else:
            found = f"it starts with the bytes {head!r}"
        raise RetargetInputError(
            f"retarget input {str(path)!r} is not {kind}: {found}; write it with "
            f"{'numpy.save' if npy else 'numpy.savez'}"
        )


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
    rot0, pose0, trans0 = (np.where(bad[:, None], 0.0, a) for a in (rot, pose, trans))
    out = forward_numpy(rot0, pose0, trans0, shape=shape)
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
        RetargetInputError: if the file is missing, has another suffix, is not of its suffix's
            type (e.g. a text file renamed ``.npy``), lacks the keys, or holds arrays of the
            wrong shape or of magnitudes implausible in metres.
    """
    path = Path(path)
    if path.suffix not in SUFFIXES:
        raise RetargetInputError(
            f"retarget input {str(path)!r}: unknown file type {path.suffix!r}; valid: "
            f"{', '.join(SUFFIXES)}"
        )
    if not path.is_file():
        raise RetargetInputError(f"retarget input {str(path)!r} does not exist")
    check_file_type(path)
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
            for names in ({k: k for k in (*MANO_KEYS, "shape")}, DATASET_KEYS):
                if {names[k] for k in MANO_KEYS} <= files:
                    shape = z[names["shape"]] if names["shape"] in files else None
                    rot, pose, trans = (z[names[k]] for k in MANO_KEYS)
                    kp = mano_keypoints(rot, pose, trans, shape)
                    check_units(kp, f"{path} (MANO-like parameters)")
                    return kp, "mano"
    except RetargetInputError:
        raise
    except (OSError, ValueError) as exc:
        raise RetargetInputError(f"cannot read retarget input {str(path)!r}: {exc}") from exc
    raise RetargetInputError(
        f"{str(path)!r} holds keys {sorted(files)}; expected {KEYPOINTS_KEY!r} (T, 21, 3), the "
        f"MANO-like parameters {', '.join(MANO_KEYS)} (and optional 'shape'), or a dataset "
        f"sequence's {', '.join(DATASET_KEYS[k] for k in MANO_KEYS)} (and optional "
        f"{DATASET_KEYS['shape']!r})"
    )


def load_dataset_sequence(root: str | os.PathLike, index: int = 0, split: str | None = None):
    """Reads one sequence of a HAOI-Lang dataset directory as keypoints to retarget.

    Args:
        root: the dataset directory (with ``manifest.json``, as ``haoi data build`` writes).
        index: sequence index within ``split`` (negative counts from the end).
        split: ``"train"``, ``"val"``, ``"test"`` or ``None`` (every sequence, as
            ``haoi data show``).

    Returns:
        ``(keypoints (T, 21, 3) metres in the object frame ("world"), record)``: the keypoints
        of the sequence's MANO-like parameters, and its ``haoi_envs.data.schema.SequenceRecord``
        (category, instance, variant, object_q ...).

    Raises:
        RetargetInputError: ``index`` out of range (the split's size is named).
        HaoiError: not a dataset (no manifest), an unknown split, a damaged shard.
    """
    from haoi_envs.data.dataset import HaoiLangDataset

    ds = HaoiLangDataset(root, split=split, verify=False)
    n = len(ds)
    if isinstance(index, bool) or not isinstance(index, int | np.integer) or not -n <= index < n:
        valid = f"valid: {-n} to {n - 1}" if n else "it is empty"
        raise RetargetInputError(
            f"--index {index} is out of range: the {split or 'whole'} split of {os.fspath(root)!r} "
            f"holds {n} sequences ({valid})"
        )
    rec = ds.record(int(index))
    kp = mano_keypoints(rec.hand_rot, rec.hand_pose, rec.hand_trans, rec.hand_shape)
    check_units(kp, f"{os.fspath(root)!r} sequence {index}")
    return kp, rec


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
