"""The stored-reference tracking expert: relabels any state of a demo's episode by time index.

At step t of an episode restarted from a demo's spec, the expert's action is
``env.tracking_action(reference[min(t, R - 1)])``: the wrist target moves toward the reference's
frame t by at most one step's limit and the finger targets are set to it (the same mapping
``haoi demos build`` used to make the demo, through the env's public API only).
"""

from __future__ import annotations

import numpy as np

from haoi_envs.errors import InvalidArgumentError


class ReferenceExpert:
    """Expert actions from a demo's per-step actuator targets.

    Args:
        env: the (unwrapped) env of the episode (``tracking_action``).
        reference: (R, nu) actuator targets per step, m and rad.
    """

    def __init__(self, env, reference: np.ndarray):
        ref = np.asarray(reference, dtype=np.float64)
        if ref.ndim != 2 or len(ref) < 1:
            raise InvalidArgumentError(f"reference must be (R, nu) targets, got {ref.shape}")
        self.env = env
        self.reference = ref

    def action(self, t: int) -> np.ndarray:
        """(A,) float32 expert action at step t (the reference's last frame is held)."""
        return self.env.tracking_action(
            self.reference[min(max(int(t), 0), len(self.reference) - 1)]
        )
