"""Retargets a real human hand sequence to the floating ShadowHand and prints the errors.

Uses the shared real sequence (``shared/data/real_hand``: 122 frames, camera frame) or, if it is
absent, a synthetic one (the Shadow's own flat hand closing into a fist while it moves, given as
camera-frame keypoints). Prints the per-group keypoint error and writes the result ``.npz``
(``robots.retarget.result`` documents its keys).

Usage: ``python examples/retarget_real_hand.py [--out out] [--input PATH] [--frame camera]``
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from robots.retarget import RetargetConfig, Retargeter
from robots.retarget.frames import CAMERA_TO_WORLD
from robots.retarget.report import error_table

REAL = (
    Path(__file__).resolve().parents[1].parent
    / "shared"
    / "data"
    / "real_hand"
    / "dexmv_relocate_mustard_joints.npy"
)
"""The shared real hand sequence, beside the repository's root."""


def synthetic_camera_sequence(frames: int = 60) -> np.ndarray:
    """(T, 21, 3) camera-frame keypoints of the ShadowHand closing while moving, metres."""
    rt = Retargeter(RetargetConfig(scale=1.0))
    names = list(rt.names.joint_names)
    qpos = np.zeros((frames, len(names)))
    for q, s in zip(qpos, np.linspace(0.0, 1.0, frames), strict=True):
        q[:3] = [0.05 * s, 0.0, 0.3]
        q[3:6] = [0.3 * s, 0.2, -0.2 * s]
        for f in ("FF", "MF", "RF", "LF"):
            q[names.index(f"shadow/{f}J2")] = 1.2 * s
            q[names.index(f"shadow/{f}J1")] = 0.9 * s
            q[names.index(f"shadow/{f}J0")] = 1.0 * s
        q[names.index("shadow/THJ4")] = 0.8 * s
        q[names.index("shadow/THJ3")] = 0.6 * s
    world = rt.keypoints_of(qpos)
    return world @ CAMERA_TO_WORLD + np.array([0.0, 0.0, 1.1])  # world -> camera, 1.1 m away


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out", help="output folder (default out/)")
    parser.add_argument("--input", default=str(REAL), help="(T, 21, 3) .npy keypoints")
    parser.add_argument("--frame", default="camera", choices=("camera", "world", "wrist"))
    args = parser.parse_args()

    path = Path(args.input)
    if path.exists():
        keypoints, source = np.load(path), path.name
    else:
        keypoints, source = synthetic_camera_sequence(), "synthetic (real sequence absent)"
        args.frame = "camera"
    retargeter = Retargeter(RetargetConfig(input_frame=args.frame))
    result = retargeter.retarget(keypoints)
    print(f"retargeted {source}: {result.num_frames} frames, {args.frame} frame")
    print(error_table(result))
    out = result.save(Path(args.out) / "retarget_real_hand.npz")
    print(f"wrote {out} (qpos {result.qpos.shape}, ctrl {result.ctrl.shape})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
