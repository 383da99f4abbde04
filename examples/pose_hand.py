"""Poses the MANO-like hand in a grasp-like pose, saves a PNG of its mesh, prints its keypoints.

Usage: ``python examples/pose_hand.py [--out out/pose_hand.png] [--flex 1.0]``
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from mpl_toolkits.mplot3d.art3d import Poly3DCollection

from haoi_envs.constants import KEYPOINT_NAMES
from haoi_envs.hand import (
    FACES,
    HINGE_LIMITS,
    HINGE_NAMES,
    forward_numpy,
    hinges_to_pose,
)

GRASP_DEG: dict[str, float] = {
    "thumb_cmc_abd": 15.0,
    "thumb_cmc_flex": 12.0,
    "thumb_cmc_rot": 10.0,
    "thumb_mcp_flex": 30.0,
    "thumb_ip_flex": 25.0,
    "index_mcp_abd": -8.0,
    "index_mcp_flex": 50.0,
    "index_pip_flex": 60.0,
    "index_dip_flex": 40.0,
    "middle_mcp_flex": 55.0,
    "middle_pip_flex": 65.0,
    "middle_dip_flex": 45.0,
    "ring_mcp_abd": 8.0,
    "ring_mcp_flex": 60.0,
    "ring_pip_flex": 70.0,
    "ring_dip_flex": 50.0,
    "little_mcp_abd": 15.0,
    "little_mcp_flex": 65.0,
    "little_pip_flex": 70.0,
    "little_dip_flex": 50.0,
}
"""A power-grasp-like pose (deg) of the hinges; the others stay at 0."""

VIEWS: tuple[tuple[str, float, float], ...] = (("top", 90.0, -90.0), ("side", 0.0, -90.0),
                                               ("oblique", 20.0, -130.0))  # fmt: skip
"""Panel title, elevation and azimuth (deg) of each view."""


def grasp_angles(flex: float) -> np.ndarray:
    """(21,) hinge angles (rad) of :data:`GRASP_DEG` scaled by ``flex``, clipped to the limits."""
    angles = np.zeros(len(HINGE_NAMES))
    for name, deg in GRASP_DEG.items():
        angles[HINGE_NAMES.index(name)] = np.radians(deg) * flex
    return np.clip(angles, HINGE_LIMITS[:, 0], HINGE_LIMITS[:, 1])


def render(vertices: np.ndarray, keypoints: np.ndarray, path: Path) -> None:
    """Saves three views of the mesh (778, 3) with its keypoints (21, 3) as a PNG."""
    fig = plt.figure(figsize=(12, 4.5))
    centre, half = vertices.mean(0), 0.5 * np.ptp(vertices, axis=0).max() + 0.01
    for i, (title, elev, azim) in enumerate(VIEWS):
        ax = fig.add_subplot(1, len(VIEWS), i + 1, projection="3d")
        ax.add_collection3d(
            Poly3DCollection(
                vertices[FACES], facecolor=(0.88, 0.7, 0.6), edgecolor=(0.35, 0.25, 0.22),
                linewidth=0.2,
            )
        )  # fmt: skip
        ax.scatter(*keypoints.T, c="crimson", s=8, depthshade=False)
        for axis, set_lim in enumerate((ax.set_xlim, ax.set_ylim, ax.set_zlim)):
            set_lim(centre[axis] - half, centre[axis] + half)
        ax.set_box_aspect((1, 1, 1))
        ax.view_init(elev, azim)
        ax.set_title(title)
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--out", type=Path, default=Path("out/pose_hand.png"))
    parser.add_argument("--flex", type=float, default=1.0, help="scale of the grasp pose")
    args = parser.parse_args()
    pose = hinges_to_pose(grasp_angles(args.flex))
    out = forward_numpy(np.zeros(3), pose, np.zeros(3))
    render(out["vertices"], out["keypoints"], args.out)
    print("keypoints (hand frame, mm):")
    for name, kp in zip(KEYPOINT_NAMES, out["keypoints"], strict=True):
        print(f"  {name:11s} {kp[0] * 1e3:8.1f} {kp[1] * 1e3:8.1f} {kp[2] * 1e3:8.1f}")
    print(f"saved {args.out}")


if __name__ == "__main__":
    main()
