"""Every example runs (each is a short script of one capability)."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _run(script: str, *args: str, timeout: float = 120) -> str:
    env = dict(os.environ, MUJOCO_GL="egl")
    res = subprocess.run(
        [sys.executable, str(ROOT / "examples" / script), *args],
        capture_output=True, text=True, timeout=timeout, env=env, cwd=ROOT,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr[-3000:]
    return res.stdout


def test_random_policy_example():
    out = _run("random_policy.py", "--steps", "30")
    assert "haoi_envs/Laptop-MANO-v0: obs" in out and "return" in out


def test_render_objects_example(tmp_path):
    out = _run("render_objects.py", "--out", str(tmp_path), "--size", "96")
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert len(pngs) == 7, out
    assert all((tmp_path / p).stat().st_size > 1000 for p in pngs)


def test_retarget_real_hand_example(tmp_path):
    out = _run("retarget_real_hand.py", "--out", str(tmp_path))
    assert "tips" in out
    assert list(tmp_path.glob("*.npz"))


def test_shadow_opens_laptop_example(tmp_path):
    out = _run("shadow_opens_laptop.py", "--out", str(tmp_path), "--grasps", "5", "--size", "64")
    assert "FOLLOWED" in out, out
    assert "the ShadowHand moved the lid as the source did in" in out
    assert list(tmp_path.glob("*.gif")), out


def test_train_lm_example(tmp_path):
    out = _run("train_lm.py", "--out", str(tmp_path), "--steps", "6", timeout=240)
    assert "trained 6 steps" in out, out
    for task in ("generation", "prediction", "interpolation"):
        assert f"{task}: " in out and (tmp_path / f"{task}.npz").is_file()
    assert "physics: the joint reached" in out
