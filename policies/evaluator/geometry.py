"""Hand-object volumes of a motion: the paper's interaction volume and the penetration volume.

* :func:`interaction_volume_cm3`: the appendix's IV, the object voxels within 1 cm of the hand
  over the whole trajectory (each voxel counted once, in the frame of the part it belongs to, so
  a voxel of a moving lid is the same voxel at every frame), cm^3;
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
        lo = np.floor((v.min(0) - near) / voxel) * voxel
        hi = v.max(0) + near
        axes = [np.arange(a, b + voxel, voxel) for a, b in zip(lo, hi, strict=True)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
        dist, _ = cKDTree(v).query(grid, distance_upper_bound=near)
        cand = grid[dist < near]
        if not len(cand):
            continue
        d = obj.part_signed_distances(cand, q[t])  # (P, N)
        inside = d.min(0) < 0
        if not inside.any():
            continue
        cand, part = cand[inside], d[:, inside].argmin(0)
        poses = obj.part_poses(q[t])[part]  # (N, 4, 4)
        local = np.einsum("nji,nj->ni", poses[:, :3, :3], cand - poses[:, :3, 3])
        cells = np.round(local / voxel).astype(np.int64)
        seen.update(zip(part.tolist(), *cells.T.tolist(), strict=True))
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
