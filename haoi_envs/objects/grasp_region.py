"""A graspable region of an object part: an oriented box and the hand's approach direction."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from haoi_envs.errors import InvalidArgumentError
from haoi_envs.objects._arrays import frozen_quat, frozen_unit, frozen_vector
from haoi_envs.objects.transforms import frame_from_z, matrix_to_quat, quat_to_matrix

GRASP_REGION_MARGIN = 0.003
"""How much the region box is inflated when labelling surface points graspable, metres."""


@dataclass(frozen=True, eq=False)
class GraspRegion:
    """Where a hand may grasp a part.

    The region is an oriented box in the part frame. By convention its own frame's +z axis is
    ``approach``, so a MuJoCo box site with the region's pose and half extents shows both.

    Attributes:
        name: unique within the object, e.g. ``"screen_front_edge"``.
        part: name of the part it belongs to.
        label: caption word(s): "front edge", "corner", "handle", "finger ring", "tip", ...
        center: ``(3,)`` box centre in the part frame, metres.
        half_extents: ``(3,)`` box half extents along the region frame axes, metres.
        quat_wxyz: ``(4,)`` region frame orientation in the part frame (its z = ``approach``).
        approach: ``(3,)`` unit vector in the part frame pointing from the surface out toward
            where the hand comes from.
    """

    name: str
    part: str
    label: str
    center: np.ndarray
    half_extents: np.ndarray
    quat_wxyz: np.ndarray
    approach: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "center", frozen_vector(self.center, 3, "region center"))
        object.__setattr__(
            self, "half_extents", frozen_vector(self.half_extents, 3, "region half extents")
        )
        object.__setattr__(self, "quat_wxyz", frozen_quat(self.quat_wxyz, "region quat"))
        object.__setattr__(self, "approach", frozen_unit(self.approach, "region approach"))
        if np.any(self.half_extents <= 0):
            raise InvalidArgumentError(f"region {self.name!r}: half extents must be positive")
        z = self.rotation[:, 2]
        if float(np.dot(z, self.approach)) < 1 - 1e-6:
            raise InvalidArgumentError(
                f"region {self.name!r}: the region frame's z axis must equal approach"
            )

    @property
    def rotation(self) -> np.ndarray:
        """``(3, 3)`` region frame orientation in the part frame."""
        return quat_to_matrix(self.quat_wxyz)

    def contains(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Whether part-frame points ``(N, 3)`` lie in the box inflated by ``margin`` metres.

        Returns:
            ``(N,)`` bool.
        """
        local = (np.asarray(points) - self.center) @ self.rotation
        return np.all(np.abs(local) <= self.half_extents + margin, axis=-1)

    @classmethod
    def from_approach(
        cls,
        name: str,
        part: str,
        label: str,
        center: ArrayLike,
        approach: ArrayLike,
        half_extents: ArrayLike,
        x_hint: ArrayLike | None = None,
    ) -> GraspRegion:
        """A region whose frame has z = ``approach`` and x as close to ``x_hint`` as possible.

        Args:
            name, part, label: see the class.
            center: ``(3,)`` box centre in the part frame, metres.
            approach: ``(3,)`` approach direction in the part frame (normalised here).
            half_extents: ``(3,)`` half extents along the region frame's x, y, z, metres.
            x_hint: ``(3,)`` direction for the region x axis (e.g. along an edge).
        """
        rot = frame_from_z(approach, x_hint)
        return cls(
            name,
            part,
            label,
            np.asarray(center),
            np.asarray(half_extents),
            matrix_to_quat(rot),
            rot[:, 2],
        )
