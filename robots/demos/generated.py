"""Generated sequences as a demo source: a directory of ``.npz`` files (``--generated GENDIR``).

Each file holds one MANO-like sequence in the dataset's format, as ``haoi generate`` writes its
``sample_K.npz`` (``hand_rot`` (T, 3), ``hand_pose`` (T, 45), ``hand_trans`` (T, 3) m,
``hand_shape`` (10,), ``object_q`` (T, J); ``category``, ``instance``, ``variant``, ``joint``,
``instruction``, ``timestep`` s), plus what it was asked to do: ``task`` (``"open"`` or
``"close"``), ``start`` and ``goal`` (J,) joint values (rad or m). The demo is kept when the
ShadowHand tracking it reaches ``goal``, the instructed target.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from haoi_envs.errors import InvalidArgumentError

REQUIRED = (
    "hand_rot", "hand_pose", "hand_trans", "hand_shape", "object_q", "category", "instance",
    "variant", "joint", "instruction", "timestep", "task", "start", "goal",
)  # fmt: skip
"""Keys every generated-sequence file must hold."""


def _scalar(v):
    v = np.asarray(v)
    return v.item() if v.ndim == 0 else v


class GeneratedSource:
    """The generated sequences of one category in a directory, in file-name order.

    Args:
        root: the directory of ``.npz`` files.
        category: keep the files of this category.

    Raises:
        InvalidArgumentError: not a directory, or a file without the required keys (named).
    """

    def __init__(self, root: str | os.PathLike, category: str):
        self.root = Path(root)
        if not self.root.is_dir():
            raise InvalidArgumentError(f"--generated {os.fspath(root)!r} is not a directory")
        self.files: list[Path] = []
        for f in sorted(self.root.glob("*.npz")):
            with np.load(f, allow_pickle=False) as z:
                missing = [k for k in REQUIRED if k not in z.files]
                if missing:
                    raise InvalidArgumentError(
                        f"generated sequence {os.fspath(f)!r} lacks {', '.join(missing)} (a "
                        f"generated demo source needs {', '.join(REQUIRED)})"
                    )
                if str(z["category"]) == category:
                    self.files.append(f)

    def __len__(self) -> int:
        return len(self.files)

    def raw(self, i: int) -> dict:
        """Sequence i as numpy arrays and Python values (``source_file`` added)."""
        with np.load(self.files[i], allow_pickle=False) as z:
            d = {k: _scalar(z[k]) for k in z.files}
        for k in ("category", "variant", "instruction", "task"):
            d[k] = str(d[k])
        d["instance"], d["joint"] = int(d["instance"]), int(d["joint"])
        d["timestep"] = float(d["timestep"])
        d["start"] = np.atleast_1d(np.asarray(d["start"], np.float64))
        d["goal"] = np.atleast_1d(np.asarray(d["goal"], np.float64))
        d["source_file"] = self.files[i].name
        return d

    def close(self) -> None:
        """Nothing to close (files are opened per read)."""
