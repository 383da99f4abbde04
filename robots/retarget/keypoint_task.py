"""A mink task that moves many sites to target positions at once (position only)."""

from __future__ import annotations

import mink
import mujoco
import numpy as np

from robots.retarget.errors import RetargetInputError


class KeypointTask(mink.Task):
    """Position-only task on a set of sites, stacked into one residual.

    Equivalent to one ``mink.FrameTask(site, "site", position_cost=w, orientation_cost=0)`` per
    site, except that the error is the plain world-frame position difference (a FrameTask with a
    zero orientation cost still expresses its position error through the SE(3) logarithm, which
    mixes in the orientation error) and that the 21 sites cost one task instead of 21: the
    Jacobian comes from ``mj_jacSite`` into a preallocated buffer.

    Error: ``e = p(q) - p*`` (3K,), metres; Jacobian: ``d p / d q`` (3K, nv).

    Optionally robust: with ``robust_delta > 0`` each site's residual gets the Huber weight
    ``min(1, delta / |e_i|)`` (iteratively reweighted least squares), so a target farther than
    ``delta`` from its site (an outlier or an unreachable point) pulls no harder than one at
    ``delta``, instead of dragging the whole hand toward it.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        site_ids: np.ndarray,
        weights: np.ndarray,
        lm_damping: float = 0.0,
        robust_delta: float = 0.0,
    ):
        """Creates the task.

        Args:
            model: the MuJoCo model.
            site_ids: (K,) site ids.
            weights: (K,) cost per site (1/m), >= 0.
            lm_damping: Levenberg-Marquardt damping (unitless), see ``mink.Task``.
            robust_delta: Huber threshold (m); 0 gives plain least squares.
        """
        self.site_ids = np.asarray(site_ids, dtype=np.int64)
        k = len(self.site_ids)
        weights = np.asarray(weights, dtype=np.float64)
        super().__init__(cost=np.repeat(weights, 3), gain=1.0, lm_damping=lm_damping)
        self.k = 3 * k
        self._nv = model.nv
        self._jac = np.zeros((3 * k, model.nv))
        self._base_cost = self.cost.copy()
        self._active_cost = self.cost.copy()
        self.robust_delta = float(robust_delta)
        self.target: np.ndarray | None = None  # (K, 3), metres

    def set_target(self, target: np.ndarray) -> None:
        """Sets the (K, 3) world target positions (metres)."""
        target = np.asarray(target, dtype=np.float64)
        if target.shape != (len(self.site_ids), 3):
            raise RetargetInputError(
                f"keypoint targets must have shape ({len(self.site_ids)}, 3), got {target.shape}"
            )
        self.target = target

    def set_active(self, mask: np.ndarray | None) -> None:
        """Ignores the sites where ``mask`` (K,) is False; ``None`` makes every site active."""
        if mask is None:
            self._active_cost[:] = self._base_cost
        else:
            self._active_cost[:] = self._base_cost * np.repeat(
                np.asarray(mask, dtype=np.float64), 3
            )
        self.cost[:] = self._active_cost

    def positions(self, configuration: mink.Configuration) -> np.ndarray:
        """(K, 3) current site positions, metres."""
        return configuration.data.site_xpos[self.site_ids]

    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        if self.target is None:
            raise mink.TargetNotSet(self.__class__.__name__)
        return (configuration.data.site_xpos[self.site_ids] - self.target).ravel()

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        m, d, jac = configuration.model, configuration.data, self._jac
        for i, sid in enumerate(self.site_ids):
            mujoco.mj_jacSite(m, d, jac[3 * i : 3 * i + 3], None, sid)
        return jac

    def compute_qp_residual(
        self, configuration: mink.Configuration
    ) -> tuple[np.ndarray, np.ndarray, float]:
        """``(cost * J, -cost * e, lm_damping * |cost * e|^2)``, as ``mink.Task`` computes it,
        with the Huber weights applied to ``cost`` first when ``robust_delta > 0``."""
        error = self.compute_error(configuration)
        if self.robust_delta > 0.0:
            dist = np.linalg.norm(error.reshape(-1, 3), axis=1)
            huber = np.sqrt(np.minimum(1.0, self.robust_delta / np.maximum(dist, 1e-12)))
            self.cost[:] = self._active_cost * np.repeat(huber, 3)
        weighted_error = self.cost * -error
        weighted_jacobian = self.cost[:, None] * self.compute_jacobian(configuration)
        return (
            weighted_jacobian,
            weighted_error,
            self.lm_damping * float(weighted_error @ weighted_error),
        )
