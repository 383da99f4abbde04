"""The environments' action mapping: actions in [-1, 1] to the hand's actuator targets, and back.

The wrist's six targets (3 slides, m; 3 Euler hinges, rad) move by at most
:data:`MAX_WRIST_STEP` / :data:`MAX_WRIST_ROT_STEP` per step at full action and stay in the
wrist's control range; each finger actuator's target is the action mapped linearly onto its
control range. In actuator order (``ManipulationScene.actuator_ids``, wrist first):
``targets = clip(a * gain + base, lo, hi)`` with ``gain`` the wrist steps then the finger half
ranges, ``base`` the current wrist target then the finger midpoints, and only the wrist clipped
(the fingers' bounds are infinite). :meth:`ActionMap.tracking_action` is the inverse.
"""

from __future__ import annotations

import numpy as np

MAX_WRIST_STEP = 0.01
"""Wrist translation per step at full action, metres."""
MAX_WRIST_ROT_STEP = 0.05
"""Wrist rotation per step at full action (Euler-angle increment), radians."""


class ActionMap:
    """Actions to actuator targets for one scene's hand.

    Args:
        ctrl_range: (n, 2) control ranges of the hand's actuators in actuator order (the six
            wrist actuators first).

    Attributes:
        wrist_target: (6,) the wrist's current targets (a view this map updates in place).
        wrist_step: (6,) the most the wrist targets move in one step at full action.
        wrist_lo: (6,) the wrist's lower control limits.
        wrist_hi: (6,) its upper limits.
        finger_mid: (n - 6,) finger control midpoints.
        finger_half: (n - 6,) finger control half ranges.
    """

    def __init__(self, ctrl_range: np.ndarray):
        n = len(ctrl_range)
        lo, hi = ctrl_range[6:, 0], ctrl_range[6:, 1]
        self.finger_mid, self.finger_half = (lo + hi) / 2, (hi - lo) / 2
        self.wrist_lo, self.wrist_hi = ctrl_range[:6, 0].copy(), ctrl_range[:6, 1].copy()
        self.wrist_step = np.array([MAX_WRIST_STEP] * 3 + [MAX_WRIST_ROT_STEP] * 3)
        self._gain = np.concatenate([self.wrist_step, self.finger_half])
        self._base = np.concatenate([np.zeros(6), self.finger_mid])
        self.wrist_target = self._base[:6]  # a view: the wrist target is base[:6]
        self._ones = np.ones(n)
        self._minus_ones = -self._ones
        inf = np.full(n - 6, np.inf)
        self._lo = np.concatenate([self.wrist_lo, -inf])
        self._hi = np.concatenate([self.wrist_hi, inf])

    def write(self, a: np.ndarray, targets: np.ndarray, targets_wrist: np.ndarray) -> None:
        """Clips the finite action ``a`` (n,) to [-1, 1] in place and writes its actuator
        targets into ``targets`` (n,); the wrist target follows (``targets_wrist`` is
        ``targets[:6]``, passed as a view made once).

        In place, with array operands and positional outputs where numpy allows them (on these
        sizes, converting a scalar or parsing a keyword costs as much as the operation).
        """
        np.maximum(a, self._minus_ones, out=a)  # a.clip(-1, 1): the values are finite
        np.minimum(a, self._ones, out=a)
        np.multiply(a, self._gain, targets)
        np.add(targets, self._base, targets)
        np.maximum(targets, self._lo, out=targets)
        np.minimum(targets, self._hi, out=targets)
        self.wrist_target[...] = targets_wrist

    def clip_wrist(self, q: np.ndarray) -> np.ndarray:
        """(6,) wrist values clipped into the wrist's control range."""
        return np.clip(q, self.wrist_lo, self.wrist_hi)

    def wrist_lag(self, targets: np.ndarray) -> float:
        """How many steps' travel (at full action) the wrist target is from ``targets[:6]``
        (clipped to the wrist's range, so an unreachable target does not count as lag)."""
        t = self.clip_wrist(np.asarray(targets, dtype=np.float64)[:6])
        return float(np.abs((t - self.wrist_target) / self.wrist_step).max())

    def tracking_action(self, targets: np.ndarray) -> np.ndarray:
        """(n,) float32 action in [-1, 1] that moves the actuator targets toward ``targets``
        (n,): the wrist by at most one step, the fingers directly."""
        t = np.asarray(targets, dtype=np.float64)
        a = np.empty(len(t), dtype=np.float32)
        a[:6] = np.clip((t[:6] - self.wrist_target) / self.wrist_step, -1.0, 1.0)
        a[6:] = np.clip((t[6:] - self.finger_mid) / self.finger_half, -1.0, 1.0)
        return a
