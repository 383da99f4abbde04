"""The pose_hand example runs and writes a real image."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
from PIL import Image

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "pose_hand.py"


def test_pose_hand_example_writes_png(tmp_path):
    out = tmp_path / "sub" / "hand.png"
    result = subprocess.run(
        [sys.executable, str(EXAMPLE), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    assert "thumb_tip" in result.stdout and "saved" in result.stdout
    assert len([ln for ln in result.stdout.splitlines() if ln.startswith("  ")]) == 21
    assert out.exists() and out.stat().st_size > 10_000
    pixels = np.asarray(Image.open(out).convert("RGB"), dtype=np.float64)
    assert pixels.shape[0] > 200 and pixels.shape[1] > 400
    skin = np.abs(pixels - np.array([224, 178, 153])).sum(-1) < 60  # the mesh colour, lit
    assert skin.mean() > 0.02 and pixels.std() > 20
