"""Where the tests find the real data of ``../shared/data`` (beside the repository's root).

It holds no tests. Importable by name because pytest puts this folder on ``sys.path``.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

SHARED = Path(__file__).resolve().parents[1].parent / "shared"
REAL_HAND = SHARED / "data" / "real_hand" / "dexmv_relocate_mustard_joints.npy"
"""The real human hand sequence (DexMV, camera frame) of ``shared/data/real_hand``."""


def require(path: Path) -> Path:
    """``path``, skipping the test where it is absent; under CI (``CI`` set) a missing file fails
    the test instead, since CI runs beside a copy of ``shared/``."""
    if not path.exists():
        if os.environ.get("CI"):
            pytest.fail(f"shared data file missing in CI: {path}")
        pytest.skip(f"shared data file absent: {path}")
    return path
