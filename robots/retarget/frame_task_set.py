"""One position-only ``mink.FrameTask`` per keypoint site: the plain-mink keypoint objective.

This is the textbook mink formulation of the keypoint objective, kept as an alternative to the
stacked :class:`~robots.retarget.keypoint_task.KeypointTask` (``RetargetConfig(keypoint_task=
"frame_tasks")``) and as the benchmark's reference: same optimum, 21 tasks instead of one.

A FrameTask with ``orientation_cost=0`` still measures its error through the SE(3) logarithm, so
each target's orientation is set to its site's current orientation when the target is set: the
error is then the pure position difference (in the site frame) at the warm start.
"""

from __future__ import annotations

import mink
import mujoco
import numpy as np


class FrameTaskSet:
    """Position-only FrameTasks on sites, with per-site costs."""

    def __init__(
        self,
        model: mujoco.MjModel,
        site_ids: np.ndarray,
        weights: np.ndarray,
        lm_damping: float = 0.0,
    ):
        """Creates the tasks.

        Args:
            model: the MuJoCo model.
            site_ids: (K,) site ids.
            weights: (K,) position cost per site (1/m).
            lm_damping: Levenberg-Marquardt damping of each task.
        """
        self.site_ids = np.asarray(site_ids, dtype=np.int64)
        self.tasks: list[mink.FrameTask] = [
            mink.FrameTask(
                int(s), "site", position_cost=float(w), orientation_cost=0.0, lm_damping=lm_damping
            )
            for s, w in zip(self.site_ids, weights, strict=True)
        ]
        self._wxyz_xyz = np.zeros(7)

    def set_target(self, targets: np.ndarray, configuration: mink.Configuration) -> None:
        """Sets the (K, 3) world targets (metres), orientations from the current sites."""
        data = configuration.data
        pose = self._wxyz_xyz
        for task, sid, target in zip(self.tasks, self.site_ids, targets, strict=True):
            mujoco.mju_mat2Quat(pose[:4], data.site_xmat[sid])
            pose[4:] = target
            task.set_target(mink.SE3(wxyz_xyz=pose))
