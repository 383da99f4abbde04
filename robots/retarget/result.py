"""The output of a retargeting run, and its ``.npz`` file format.

File format (``RetargetResult.save``; every array in SI units):

========================  ===============  =================================================
key                       shape, dtype     content
========================  ===============  =================================================
``qpos``                  (T, 30) float64  hand joint positions in ``joint_names`` order: the
                                           6 wrist-base joints (m, rad) then the Shadow's 24
``joint_names``           (30,) str        prefixed joint names
``ctrl``                  (T, 26) float64  position-actuator targets, ``actuator_names`` order
``actuator_names``        (26,) str        prefixed actuator names
``keypoint_error``        (T, 21) float64  distance from each robot keypoint site to its
                                           (scaled) target, metres; NaN on invalid frames
``robot_keypoints``       (T, 21, 3)       the robot's keypoint sites, world frame, metres
``target_keypoints``      (T, 21, 3)       the targets: input keypoints in the world frame,
                                           scaled by ``scale`` about the wrist, metres
``held``                  (T,) bool        the frame repeats the last solution (invalid input
                                           or a failed solve)
``invalid``               (T,) bool        the input frame had missing/non-finite keypoints
``iterations``            (T,) int64       solver iterations spent on the frame
``frame_time_s``          (T,) float64     wall time of each frame's solve, seconds
``scale``                 () float64       human-to-robot scale used
``solve_time_s``          () float64       wall time of the solve loop (calibration excluded)
``calibration_time_s``    () float64       wall time of the scale calibration
``input_frame``           () str           frame the input was given in
``config_json``           () str           the ``RetargetConfig`` as JSON
========================  ===============  =================================================
"""

from __future__ import annotations

import os
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from haoi_envs.cli.outputs import apply_umask, make_dirs
from haoi_envs.constants import KEYPOINT_GROUPS
from haoi_envs.errors import OutputPathError
from robots.retarget.errors import RetargetInputError

ARRAY_KEYS: tuple[str, ...] = (
    "qpos", "ctrl", "keypoint_error", "robot_keypoints", "target_keypoints", "held", "invalid",
    "iterations", "frame_time_s",
)  # fmt: skip
NAME_KEYS: tuple[str, ...] = ("joint_names", "actuator_names")
SCALAR_KEYS: tuple[str, ...] = ("scale", "solve_time_s", "calibration_time_s")
TEXT_KEYS: tuple[str, ...] = ("input_frame", "config_json")
FILE_KEYS: tuple[str, ...] = ARRAY_KEYS + NAME_KEYS + SCALAR_KEYS + TEXT_KEYS


@dataclass(frozen=True)
class RetargetResult:
    """A retargeted ShadowHand trajectory (see the module docstring for the fields)."""

    qpos: np.ndarray  # (T, 30), m / rad
    joint_names: tuple[str, ...]
    ctrl: np.ndarray  # (T, 26), m / rad
    actuator_names: tuple[str, ...]
    keypoint_error: np.ndarray  # (T, 21), metres
    robot_keypoints: np.ndarray  # (T, 21, 3), metres
    target_keypoints: np.ndarray  # (T, 21, 3), metres
    held: np.ndarray  # (T,), bool
    invalid: np.ndarray  # (T,), bool
    iterations: np.ndarray  # (T,), int
    frame_time_s: np.ndarray  # (T,), seconds
    scale: float
    solve_time_s: float
    calibration_time_s: float
    input_frame: str
    config_json: str

    @property
    def num_frames(self) -> int:
        """Number of frames T."""
        return int(self.qpos.shape[0])

    @property
    def ms_per_frame(self) -> float:
        """Mean solve time per frame, milliseconds (calibration excluded)."""
        return 1e3 * self.solve_time_s / max(self.num_frames, 1)

    def valid_errors(self) -> np.ndarray:
        """(V, 21) keypoint errors of the frames that were solved (not held), metres."""
        return self.keypoint_error[~self.held]

    def group_errors(self) -> dict[str, dict[str, float]]:
        """Mean, p95 and max keypoint error (m) per group of ``KEYPOINT_GROUPS`` and ``"all"``,
        over the solved frames."""
        err = self.valid_errors()
        groups = {**{k: list(v) for k, v in KEYPOINT_GROUPS.items()}, "all": list(range(21))}
        out = {}
        for name, idx in groups.items():
            e = err[:, idx].ravel()
            if e.size == 0:
                out[name] = {"mean": float("nan"), "p95": float("nan"), "max": float("nan")}
            else:
                out[name] = {
                    "mean": float(e.mean()),
                    "p95": float(np.percentile(e, 95)),
                    "max": float(e.max()),
                }
        return out

    def save(self, path: str | os.PathLike) -> Path:
        """Writes the result as ``.npz`` atomically (temporary file, then ``os.replace``).

        An existing file of that name is replaced (the ``haoi retarget`` command refuses one
        unless ``--overwrite``). The file gets the mode a plain ``open`` would give it (0666 less
        the umask).

        Args:
            path: destination; its folder is created if needed.

        Returns:
            The path written.

        Raises:
            OutputPathError: the path is a directory, or a folder of it is a regular file.
        """
        path = Path(path)
        if path.is_dir():
            raise OutputPathError(f"retarget result {str(path)!r} is a directory; give a file path")
        make_dirs(path.parent, "folder of the retarget result")
        arrays = {k: np.asarray(getattr(self, k)) for k in ARRAY_KEYS}
        arrays.update({k: np.asarray(getattr(self, k), dtype=str) for k in NAME_KEYS})
        arrays.update({k: np.float64(getattr(self, k)) for k in SCALAR_KEYS})
        arrays.update({k: np.str_(getattr(self, k)) for k in TEXT_KEYS})
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez(f, **arrays)  # type: ignore[arg-type]  # numpy's stub: **arrays might fill allow_pickle
            apply_umask(tmp)
            os.replace(tmp, path)
        except BaseException:
            if os.path.exists(tmp):
                os.unlink(tmp)
            raise
        return path

    @classmethod
    def load(cls, path: str | os.PathLike) -> RetargetResult:
        """Reads a result written by :meth:`save`.

        Raises:
            RetargetInputError: if the file is missing, not an npz, or lacks a key.
        """
        path = Path(path)
        if not path.is_file():
            raise RetargetInputError(f"retarget result file {str(path)!r} does not exist")
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [k for k in FILE_KEYS if k not in z.files]
                if missing:
                    raise RetargetInputError(
                        f"{str(path)!r} is not a retarget result: missing key(s) {missing}; "
                        f"expected {', '.join(FILE_KEYS)}"
                    )
                data = {k: z[k] for k in FILE_KEYS}
        except (OSError, ValueError) as exc:
            raise RetargetInputError(f"cannot read retarget result {str(path)!r}: {exc}") from exc
        return cls(
            qpos=data["qpos"].astype(np.float64),
            joint_names=tuple(str(s) for s in data["joint_names"]),
            ctrl=data["ctrl"].astype(np.float64),
            actuator_names=tuple(str(s) for s in data["actuator_names"]),
            keypoint_error=data["keypoint_error"].astype(np.float64),
            robot_keypoints=data["robot_keypoints"].astype(np.float64),
            target_keypoints=data["target_keypoints"].astype(np.float64),
            held=data["held"].astype(bool),
            invalid=data["invalid"].astype(bool),
            iterations=data["iterations"].astype(np.int64),
            frame_time_s=data["frame_time_s"].astype(np.float64),
            scale=float(data["scale"]),
            solve_time_s=float(data["solve_time_s"]),
            calibration_time_s=float(data["calibration_time_s"]),
            input_frame=str(data["input_frame"]),
            config_json=str(data["config_json"]),
        )
