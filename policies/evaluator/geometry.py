"""Hand-object volumes of a motion: the paper's interaction volume and the penetration volume.

* :func:`interaction_volume_cm3`: the appendix's IV, the object voxels within 1 cm of the hand
  over the whole trajectory (each part voxelised on a grid fixed in its own frame, so a voxel of
  a moving lid is the same voxel at every frame and counts once), cm^3;
* :func:`penetration_volume_cm3`: the mean over keyframes of the volume where the hand and the
  object overlap (:func:`policies.tokenizer.metrics.penetration_volume_m3`), cm^3.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.spatial import cKDTree

IV_VOXEL_M = 0.005
"""Voxel edge of the interaction volume, m."""
IV_NEAR_M = 0.01
"""A voxel counts when a hand vertex is nearer than this (the appendix's epsilon), m."""


def interaction_volume_cm3(
    obj, vertices: np.ndarray, q: np.ndarray, voxel: float = IV_VOXEL_M, near: float = IV_NEAR_M
) -> float:
    """Object voxels within ``near`` of the hand at any frame, cm^3.

    Each part is voxelised on a grid fixed in its own frame, so a voxel of a moving part is the
    same voxel at every frame; a voxel counts once over the trajectory when it lies inside the
    object (owned by its part: that part's signed distance is the object's and negative) and a
    hand vertex is nearer than ``near`` at some frame.

    Args:
        obj: the articulated object.
        vertices: (T, V, 3) hand mesh vertices per frame, object frame, m.
        q: (T, J) the object's joint values per frame.
        voxel: voxel edge, m.
        near: distance threshold, m.
    """
    vertices = np.asarray(vertices, np.float64)
    q = np.asarray(q, np.float64)
    seen: set = set()
    for t in range(len(vertices)):
        v = vertices[t]
        tree = cKDTree(v)
        poses = obj.part_poses(q[t])  # (P, 4, 4)
        for p in range(len(poses)):
            R, o = poses[p, :3, :3], poses[p, :3, 3]
            local = (v - o) @ R  # hand in the part's frame
            lo = np.floor((local.min(0) - near) / voxel - 0.5).astype(np.int64)
            hi = np.ceil((local.max(0) + near) / voxel - 0.5).astype(np.int64)
            axes = [np.arange(a, b + 1) for a, b in zip(lo, hi, strict=True)]
            cells = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
            # voxel centres sit between grid planes, never on a part's round-number faces
            world = ((cells + 0.5) * voxel) @ R.T + o
            dist, _ = tree.query(world, distance_upper_bound=near)
            keep = dist < near
            if not keep.any():
                continue
            cells, world = cells[keep], world[keep]
            d = obj.part_signed_distances(world, q[t])  # (P, N)
            own = (d.argmin(0) == p) & (d[p] < 0)
            seen.update((p, *c) for c in cells[own].tolist())
    return len(seen) * voxel**3 * 1e6


def penetration_volume_cm3(obj, vertices: np.ndarray, q: np.ndarray) -> float:
    """Mean over frames of the hand-object overlap volume, cm^3.

    Args:
        obj: the articulated object.
        vertices: (T, V, 3) hand mesh vertices per frame, object frame, m.
        q: (T, J) the object's joint values per frame.
    """
    from policies.tokenizer.metrics import penetration_volume_m3

    vols = [
        penetration_volume_m3(
            torch.as_tensor(vertices[t], dtype=torch.float32), obj, torch.as_tensor(q[t])
        )
        for t in range(len(vertices))
    ]
    return 1e6 * float(np.mean(vols)) if vols else 0.0
