"""The known frames of a prompt as tokens: a context sequence, or the start state's one frame."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch

from haoi_envs.data.schema import (
    HAND_POSE,
    HAND_ROT,
    HAND_SHAPE,
    HAND_TRANS,
    JOINT,
    OBJECT_J,
    OBJECT_Q,
)
from policies.lm.errors import LMInputError
from policies.lm.sequences import keyframe_indices

TOKENS = "tokens"
"""Key of the (K, columns) int64 keyframe tokens in a generated sequence's file."""


def context_tokens(tokenizer, config, context, obj, joint: int) -> torch.Tensor:
    """(K, columns) tokens of a context: tokens, or dataset-format frames to tokenise.

    Args:
        tokenizer: the frozen :class:`~policies.tokenizer.Tokenizer`.
        config: the language model's :class:`~policies.lm.config.LMConfig` (columns, frame
            stride and bound of the keyframes).
        context: (K, columns) integer tokens; or a mapping with ``tokens``; or dataset-format
            frames ``hand_rot`` (T, 3), ``hand_pose`` (T, 45), ``hand_trans`` (T, 3) m,
            ``object_J`` (T, 3) (and ``object_q``, ``hand_shape``), thinned to keyframes here.
        obj: the articulated object.
        joint: the moved joint.

    Raises:
        LMInputError: tokens of the wrong shape or type, or a mapping without either.
    """
    n = config.columns
    if isinstance(context, torch.Tensor | np.ndarray) and np.ndim(context) == 2:
        t = torch.as_tensor(np.asarray(context))
        if t.shape[1] != n or t.dtype.is_floating_point:
            raise LMInputError(
                "context", f"tokens must be (K, {n}) integers, got {tuple(t.shape)} {t.dtype}"
            )
        return t.long()
    if isinstance(context, Mapping):
        if TOKENS in context:
            return context_tokens(tokenizer, config, np.asarray(context[TOKENS]), obj, joint)
        if HAND_ROT not in context:
            raise LMInputError(
                "context",
                f"needs {TOKENS!r} (K, {n}) or the frames "
                f"{HAND_ROT!r}, {HAND_POSE!r}, {HAND_TRANS!r}, {OBJECT_J!r}",
            )
        T = np.asarray(context[HAND_ROT]).shape[0]
        kf = keyframe_indices(T, config.frame_stride, config.max_frames)
        sub = {
            k: np.asarray(v)[kf]
            for k, v in context.items()
            if k in (HAND_ROT, HAND_POSE, HAND_TRANS, OBJECT_J, OBJECT_Q)
        }
        if HAND_SHAPE in context:
            sub[HAND_SHAPE] = np.asarray(context[HAND_SHAPE])
        return tokenizer.encode(sub, obj, joint=joint)
    raise LMInputError(
        "context",
        f"must be tokens (K, {n}) or a mapping of frames, got {type(context).__name__}",
    )


def context_frames(config, context, task: str):
    """A completion context's known keyframes as hand parameters, or ``None`` when the context
    is given as tokens (no frames to join to).

    Args:
        config: the language model's :class:`~policies.lm.config.LMConfig`.
        context: the context as :func:`context_tokens` reads it.
        task: ``"prediction"`` or ``"interpolation"`` (which keyframes are known).

    Returns:
        A :class:`~policies.lm.join_known.KnownFrames` at the context's keyframes.
    """
    from policies.lm.join_known import KnownFrames
    from policies.lm.prompts import known_frames

    if not isinstance(context, Mapping) or TOKENS in context:
        return None
    if any(k not in context for k in (HAND_ROT, HAND_POSE, HAND_TRANS)):
        return None
    T = np.asarray(context[HAND_ROT]).shape[0]
    kf = keyframe_indices(T, config.frame_stride, config.max_frames)
    known = np.zeros(len(kf), dtype=bool)
    known[known_frames(task, len(kf), config)] = True
    rot, pose, trans = (
        np.asarray(context[k], np.float64)[kf] for k in (HAND_ROT, HAND_POSE, HAND_TRANS)
    )
    value = None
    if OBJECT_Q in context and JOINT in context:
        value = np.asarray(context[OBJECT_Q], np.float64)[kf, int(np.asarray(context[JOINT]))]
    return KnownFrames(rot, pose, trans, known, value)


def start_tokens(tokenizer, obj, joint: int, q0: np.ndarray) -> torch.Tensor:
    """(1, columns) tokens of one frame at the start state ``q0`` (J,): the generation prompt
    reads its <j>; the decoding rules use it as the probe frame."""
    axis = obj.joint_axis_world(joint, None)
    jv = (axis / np.linalg.norm(axis) * q0[joint])[None].astype(np.float32)
    frame = {
        HAND_ROT: np.zeros((1, 3), np.float32),
        HAND_POSE: np.zeros((1, 45), np.float32),
        HAND_TRANS: np.zeros((1, 3), np.float32),
        OBJECT_J: jv,
        OBJECT_Q: q0[None].astype(np.float32),
    }
    return tokenizer.encode(frame, obj, joint=joint, search=1)
