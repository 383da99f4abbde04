"""A labelled surface point cloud of an articulated object."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class PointCloud:
    """Points sampled on an object's surface at one joint state.

    Attributes:
        points: ``(N, 3)`` positions in the object frame, metres.
        normals: ``(N, 3)`` unit outward surface normals in the object frame.
        part_id: ``(N,)`` int, index of the part each point lies on.
        graspable: ``(N,)`` bool, whether the point lies in a grasp region of its part (the
            region box inflated by ``GRASP_REGION_MARGIN``).
    """

    points: np.ndarray
    normals: np.ndarray
    part_id: np.ndarray
    graspable: np.ndarray

    def __len__(self) -> int:
        return int(self.points.shape[0])
