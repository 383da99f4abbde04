"""A joint trajectory moved to begin at another start state, its end kept.

Both consumers of a recorded or decoded motion meet an object that starts elsewhere than the
motion did: the retargeter carries a source sequence to the env's start (``robots.retarget``),
and the language model's decoded joint values start at a codebook's value rather than the asked
start (``policies.lm.generated_sequence``). Both shift the trajectory by the start offset in
full while the joint has not moved and fade the offset out with the joint's progress.
"""

from __future__ import annotations

import numpy as np


def anchored_to_start(values: np.ndarray, start, shift_still: bool = False, end=None) -> np.ndarray:
    """``values[t] + (start - values[0]) (1 - p_t)``, ``p_t`` the progress towards the end.

    ``p_t = clip((values[t] - values[0]) / (values[-1] - values[0]), 0, 1)`` per joint: the
    trajectory begins at ``start``, ends where it ended, and stays monotonic where it was.
    With ``end``, it also ends there: ``+ (end - values[-1]) p_t``, the same progress easing
    in the end's offset as it eases out the start's (a joint that does not move is never moved
    to ``end``: it has no progress to ease along).

    Args:
        values: (T,) or (T, J) joint values, rad or m.
        start: scalar or (J,) start state.
        shift_still: a joint whose trajectory does not move (|end - begin| <= 1e-9) is shifted
            whole to ``start`` (True) or kept as it is (False).
        end: scalar or (J,) value to end on, or ``None``: the trajectory's own end.

    Returns:
        Array of ``values``' shape, float64.
    """
    v = np.asarray(values, dtype=np.float64)
    start = np.asarray(start, dtype=np.float64)
    span = v[-1] - v[0]
    moving = np.abs(span) > 1e-9
    ratio = (v - v[0]) / np.where(moving, span, 1.0)
    progress = np.clip(np.where(moving, ratio, 0.0 if shift_still else 1.0), 0.0, 1.0)
    out = v + (start - v[0]) * (1.0 - progress)
    if end is not None:
        out = out + (np.asarray(end, dtype=np.float64) - v[-1]) * np.where(moving, progress, 0.0)
    return out
