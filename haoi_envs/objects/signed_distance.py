"""Signed-distance queries of an articulated object at a joint state (numpy and torch).

Sign convention: NEGATIVE inside, positive outside, metres (``trimesh``'s
``proximity.signed_distance`` uses the opposite sign). The per-part evaluator,
:class:`~haoi_envs.objects.part_sdf.PartSdf`, is built on the first query and cached on the
object.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

if TYPE_CHECKING:
    import torch

    from haoi_envs.objects.part import Part
    from haoi_envs.objects.part_sdf import PartSdf


class SignedDistanceMixin:
    """The signed-distance methods of :class:`~haoi_envs.objects.ArticulatedObject`.

    Reads the object's ``_parts``, ``part_poses`` and ``check_q``; caches the evaluator in
    ``_sdf`` (``None`` until the first query).
    """

    if TYPE_CHECKING:
        _parts: tuple[Part, ...]
        _sdf: PartSdf | None

        def part_poses(self, q: ArrayLike | None = None) -> np.ndarray: ...

        def check_q(self, q: ArrayLike | None) -> np.ndarray: ...

    @property
    def _part_sdf(self) -> PartSdf:
        if self._sdf is None:
            from haoi_envs.objects.part_sdf import PartSdf

            self._sdf = PartSdf(self._parts)
        return self._sdf

    def part_signed_distances(self, points: ArrayLike, q: ArrayLike | None = None) -> np.ndarray:
        """Signed distance of points to each part (negative inside).

        Args:
            points: ``(N, 3)`` object-frame points, metres.
            q: ``(J,)`` joint state.

        Returns:
            ``(P, N)`` metres.
        """
        return self._part_sdf.distances(np.asarray(points), self.part_poses(self.check_q(q)))

    def signed_distance(self, points: ArrayLike, q: ArrayLike | None = None) -> np.ndarray:
        """Signed distance to the object: NEGATIVE inside, positive outside, metres.

        The minimum over parts. Box/cylinder/capsule/sphere primitives are exact analytic
        SDFs (their union: exact outside, a lower bound of the depth inside); mesh primitives use
        a KD-tree-accelerated exact point-triangle distance. Note: ``trimesh`` uses the opposite
        sign.

        Args:
            points: ``(N, 3)`` object-frame points, metres.
            q: ``(J,)`` joint state (``None``: closed).

        Returns:
            ``(N,)`` metres.
        """
        return self.part_signed_distances(points, q).min(axis=0)

    def nearest_part(self, points: ArrayLike, q: ArrayLike | None = None) -> np.ndarray:
        """``(N,)`` int: index of the part with the smallest signed distance to each point."""
        return self.part_signed_distances(points, q).argmin(axis=0)

    def signed_distance_torch(self, points: torch.Tensor, part_poses: torch.Tensor) -> torch.Tensor:
        """Differentiable signed distance (negative inside), for losses.

        Analytic primitives are exact; mesh primitives use a trilinearly interpolated SDF grid
        (built once per part, ``mesh_sdf.GRID_RESOLUTION`` cells along the longest side).

        Args:
            points: ``(..., N, 3)`` object-frame points, metres.
            part_poses: ``(..., P, 4, 4)`` part poses (e.g. ``part_poses_torch(q)``); batch
                dimensions broadcast with those of ``points``.

        Returns:
            ``(..., N)`` metres, differentiable in ``points`` and ``part_poses``.
        """
        return self._part_sdf.distances_torch(points, part_poses).amin(-2)
