"""The environments' observation spaces and the point-cloud part of their observations.

The state vector itself is read by :class:`~haoi_envs.envs.scene_reader.SceneReader`; with
``obs_mode="state+points"`` the observation adds the object's surface points at the current joint
state, sampled once on the object at q = 0 and carried by the parts' simulated poses
(:class:`ObjectPoints`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import mujoco
import numpy as np
from gymnasium import spaces

if TYPE_CHECKING:
    from haoi_envs.objects import ArticulatedObject

OBS_MODES = ("state", "state+points")
"""The observation modes: the state vector, or a dict of it and the labelled point cloud."""


def observation_space(obs_mode: str, state_size: int, num_points: int) -> spaces.Space:
    """The observation space of a mode.

    Args:
        obs_mode: one of :data:`OBS_MODES`.
        state_size: length D of the state vector.
        num_points: points N of the point cloud (``"state+points"``).

    Returns:
        ``Box((D,), float64)`` for ``"state"``; for ``"state+points"`` a ``Dict`` of it
        (``state``), ``points`` ``Box((N, 3), float32)`` (m) and ``point_labels``
        ``Box((N, 2), float32)`` in [0, 1].
    """
    state = spaces.Box(-np.inf, np.inf, (state_size,), np.float64)
    if obs_mode == "state":
        return state
    return spaces.Dict(
        {
            "state": state,
            "points": spaces.Box(-np.inf, np.inf, (num_points, 3), np.float32),
            "point_labels": spaces.Box(0.0, 1.0, (num_points, 2), np.float32),
        }
    )


def space_obs_mode(space: spaces.Space) -> tuple[str, int]:
    """The observation mode of an observation space made by :func:`observation_space` and its
    points N (0 for ``"state"``)."""
    if isinstance(space, spaces.Dict):
        points = space["points"].shape
        assert points is not None, "the points of a state+points space are a Box"
        return "state+points", int(points[0])
    return "state", 0


def describe_obs_mode(obs_mode: str, num_points: int) -> str:
    """A mode for messages: ``'state'`` or ``'state+points' (N points)``."""
    return repr(obs_mode) + (f" ({num_points} points)" if obs_mode == "state+points" else "")


class ObjectPoints:
    """An object's surface points in their part frames, placed by a simulation's part poses.

    Args:
        obj: the object.
        num_points: points N (sampled with seed 0 at q = 0).
        moved_part: index of the part the task moves.
        part_body_ids: ``(P,)`` MuJoCo body id of each part (``ManipulationScene.part_body_ids``).

    Attributes:
        local: ``(N, 3)`` float64 the points in their parts' frames, m.
        part: ``(N,)`` int the part of each point.
        labels: ``(N, 2)`` float32 per point ``[on the moved part, graspable]`` in {0, 1}.
    """

    def __init__(
        self, obj: ArticulatedObject, num_points: int, moved_part: int, part_body_ids: np.ndarray
    ):
        pc = obj.sample_point_cloud(num_points, q=None, seed=0)
        poses0 = obj.part_poses(np.zeros(obj.num_joints))  # (P, 4, 4)
        pid = pc.part_id
        inv = np.linalg.inv(poses0)[pid]  # (N, 4, 4)
        self.local = np.einsum("nij,nj->ni", inv[:, :3, :3], pc.points) + inv[:, :3, 3]
        self.part = pid
        self.labels = np.stack(
            [(pid == moved_part).astype(np.float32), pc.graspable.astype(np.float32)], 1
        )
        self._bodies = part_body_ids[pid]  # (N,)

    def points(self, data: mujoco.MjData) -> np.ndarray:
        """(N, 3) float32 the points at ``data``'s part poses (its ``xpos``/``xmat``), object
        frame, m."""
        bid = self._bodies
        R = data.xmat[bid].reshape(-1, 3, 3)
        pts = np.einsum("nij,nj->ni", R, self.local) + data.xpos[bid]
        return pts.astype(np.float32)
