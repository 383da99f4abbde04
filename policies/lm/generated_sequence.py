"""Generated sequences: decoded keyframe tokens in the dataset's sequence format.

:func:`decode_sequence` turns a language model's keyframe tokens into full-rate dataset-format
arrays (:class:`GeneratedSequence`), so rendering, retargeting and the physics check read a
generated sequence as they read a dataset one; :func:`load_sequence` reads one back.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import torch

from haoi_envs.data.schema import (
    CATEGORY,
    HAND_POSE,
    HAND_QPOS,
    HAND_ROT,
    HAND_SHAPE,
    HAND_TRANS,
    INSTANCE,
    INSTRUCTION,
    JOINT,
    KEYPOINTS,
    OBJECT_J,
    OBJECT_Q,
    TIMESTEP,
    VARIANT,
)
from haoi_envs.objects.start_anchor import anchored_to_start
from policies.lm.config import LMConfig
from policies.lm.context_tokens import TOKENS
from policies.lm.errors import LMInputError
from policies.lm.join_known import KnownFrames, join_known
from policies.lm.sequences import upsample

KEYFRAMES = "keyframes"
"""Key of the (K,) int64 frame index of each keyframe in the upsampled sequence."""
TASK_KEY = "lm_task"
"""Key of the task (generation, prediction, interpolation) that produced a sequence."""


@dataclass(frozen=True)
class GeneratedSequence:
    """One proposed sequence.

    Attributes:
        tokens: (K, columns) int64 keyframe tokens (the model's output; for prediction and
            interpolation the known frames' tokens are merged in at their places).
        arrays: dataset-format arrays at the full rate: ``hand_rot`` (T, 3), ``hand_pose``
            (T, 45), ``hand_trans`` (T, 3) m, ``keypoints`` (T, 21, 3) m, ``hand_qpos``
            (T, 27), ``object_q`` (T, J), ``object_J`` (T, 3), ``hand_shape`` (10,), and
            ``tokens``, ``keyframes``.
        meta: ``category``, ``instance``, ``variant``, ``joint``, ``instruction``,
            ``timestep``, ``lm_task``.
    """

    tokens: torch.Tensor
    arrays: dict[str, np.ndarray]
    meta: dict

    def as_dict(self) -> dict:
        """Arrays and meta in one mapping (what the physics check and the renderers read)."""
        return {**self.arrays, **self.meta}

    def save(self, path: str | os.PathLike) -> str:
        """Writes the sequence as ``.npz`` (numbers and strings only; atomic)."""
        from haoi_envs.atomic import atomic_savez

        path = os.fspath(path)
        atomic_savez(path, {**self.arrays, **self.meta})
        return path


def load_sequence(path: str | os.PathLike) -> dict:
    """Reads a sequence ``.npz`` (generated, or any dataset-format arrays) without pickle.

    Raises:
        LMInputError: not a readable ``.npz`` of arrays.
    """
    try:
        with np.load(os.fspath(path), allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    except (OSError, ValueError) as e:
        raise LMInputError(
            "context", f"{os.fspath(path)!r} is not a readable .npz of arrays ({e})"
        ) from None


def anchored_joint(values: np.ndarray, start: float, end: float | None = None) -> np.ndarray:
    """A decoded joint trajectory moved to begin at the object's start state, float32: the
    offset fades out with the joint's progress and the decoded end (the amount) is kept; one
    that does not move is shifted whole
    (:func:`haoi_envs.objects.start_anchor.anchored_to_start`). With ``end``, the trajectory
    also ends there: the end's offset fades in with the same progress, so it stays monotonic
    where it was. A trajectory that ends where it began (a still one, or one that goes and
    comes back) has no progress to ease along: it is shifted whole and ``end`` is ignored.

    Args:
        values: (T,) decoded joint values, rad or m.
        start: the object's joint value at the start.
        end: the value to end on (the instruction's stated amount,
            :func:`policies.lm.amount_constraint.stated_end`), or ``None``: the decoded end.
    """
    return anchored_to_start(values, start, shift_still=True, end=end).astype(np.float32)


def decode_sequence(
    tokenizer,
    cfg: LMConfig,
    tokens: torch.Tensor,
    obj,
    joint: int,
    q0: np.ndarray,
    instruction: str,
    task: str,
    shape=None,
    follow_from: int | None = None,
    device: str | torch.device = "cpu",
    known: KnownFrames | None = None,
    touch: bool = False,
    hold: bool = False,
    amount: tuple[float, ...] = (),
) -> GeneratedSequence:
    """Decodes keyframe tokens into a full-rate dataset-format sequence.

    Args:
        tokenizer: the frozen tokenizer the tokens speak.
        cfg: the language model's configuration (frame stride). The sequence's period comes
            from its motion (:func:`policies.lm.motion_timing.decoded_timestep`).
        tokens: (K, columns) int64 keyframe tokens.
        obj: the articulated object.
        joint: the moved joint.
        q0: (J,) the object's joint values at the start.
        instruction: the instruction (kept in the meta).
        task: the task that produced the tokens (kept in the meta).
        shape: (10,) hand shape (default: the mean hand).
        follow_from: the full-rate frame from which the wrist is carried with the moved part
            (:func:`policies.lm.follow_part.follow_part`); ``None``: the wrist as decoded.
            Given, the moved joint also starts where the object is: the decoded values (a
            codebook's, up to 0.23 rad off the start on scissors) are anchored to ``q0``
            (:func:`anchored_joint`) and the carried wrist follows the part from its decoded
            pose at ``follow_from`` to the anchored one.
        device: where the hand model runs.
        known: a completion's known keyframes: the output keeps them and joins its generated
            keyframes to them (:func:`policies.lm.join_known.join_known`); ``None``: every
            keyframe as decoded.
        touch: with ``follow_from``: a hand left a little off the moved part's pushing side
            at that frame is moved onto it
            (:func:`policies.lm.contact_closure.close_contact_gap`).
        hold: with ``follow_from``: the fingers keep that frame's articulation from there on
            (:func:`policies.lm.finger_hold.hold_fingers`).
        amount: with ``follow_from``: the values the instruction's stated amount means (rad or
            m; :attr:`JointAmount.targets <policies.lm.amount_constraint.JointAmount>`); the
            anchored joint trajectory ends on the one nearest its decoded end where that lies
            within :data:`~policies.lm.amount_constraint.END_SNAP_TOLERANCES` tolerances of
            it (:func:`policies.lm.amount_constraint.stated_end`). Empty: the decoded end.
    """
    from haoi_envs.hand.mjcf import continuous_wrist_angles, params_to_qpos
    from policies.lm.motion_timing import decoded_timestep

    dec = tokenizer.decode(tokens, obj, shape=shape, joint=joint)
    lo, hi = (float(v) for v in obj.joint_ranges[joint])
    axis = obj.joint_axis_world(joint, None)
    axis = axis / np.linalg.norm(axis)
    if dec.joint_vec is not None:
        value = np.clip(dec.joint_vec.numpy() @ axis, lo, hi)
    else:
        value = np.full(len(tokens), q0[joint])
    q = np.repeat(q0[None], len(tokens), 0)
    q[:, joint] = value
    rot_k, pose_k, trans_k = dec.rot.numpy(), dec.pose.numpy(), dec.trans.numpy()
    if known is not None:
        rot_k, pose_k, trans_k, q[:, joint] = join_known(
            rot_k, pose_k, trans_k, q, obj, joint, known
        )
    rot, pose, trans, extra = upsample(rot_k, pose_k, trans_k, {"q": q}, cfg.frame_stride)
    q_full = extra["q"].astype(np.float32)
    q_full[:, joint] = np.clip(q_full[:, joint], lo, hi)
    if follow_from is not None:
        from policies.lm.amount_constraint import stated_end
        from policies.lm.follow_part import follow_part

        decoded = float(q_full[follow_from, joint])
        end = stated_end(float(q_full[-1, joint]), amount, obj.joints[joint].type)
        anchored = anchored_joint(q_full[:, joint], float(q0[joint]), end)
        q_full[:, joint] = np.clip(anchored, lo, hi)
        rot, trans = follow_part(rot, trans, obj, joint, q_full, follow_from, q_ref=decoded)
        if hold:
            from policies.lm.finger_hold import hold_fingers

            pose = hold_fingers(pose, follow_from)
    hand = tokenizer.model.hand
    if follow_from is not None and touch:
        from policies.lm.contact_closure import close_contact_gap

        rot, trans = close_contact_gap(
            rot, pose, trans, hand, obj, joint, q_full, follow_from, shape, device
        )
    sh = (
        None
        if shape is None
        else torch.as_tensor(shape, dtype=torch.float32)[None].expand(len(rot), 10)
    )
    with torch.no_grad():
        kp = (
            hand(
                torch.from_numpy(rot).to(device),
                torch.from_numpy(pose).to(device),
                torch.from_numpy(trans).to(device),
                None if sh is None else sh.to(device),
            )
            .keypoints.cpu()
            .numpy()
        )
    K = len(tokens)
    qpos = params_to_qpos(rot, trans, pose, clip=True)
    qpos[:, 3:6] = continuous_wrist_angles(qpos[:, 3:6])
    arrays = {
        HAND_ROT: rot,
        HAND_POSE: pose,
        HAND_TRANS: trans,
        KEYPOINTS: kp.astype(np.float32),
        HAND_QPOS: qpos.astype(np.float32),
        OBJECT_Q: q_full,
        OBJECT_J: (q_full[:, joint : joint + 1] * axis).astype(np.float32),
        HAND_SHAPE: np.zeros(10, np.float32) if shape is None else np.asarray(shape, np.float32),
        TOKENS: tokens.numpy().astype(np.int64),
        KEYFRAMES: (np.arange(K) * cfg.frame_stride).astype(np.int64),
    }
    meta = {
        CATEGORY: obj.category,
        INSTANCE: int(obj.instance or 0),
        VARIANT: obj.variant or "",
        JOINT: int(joint),
        INSTRUCTION: instruction,
        TIMESTEP: decoded_timestep(kp, q_full, obj, joint),
        TASK_KEY: task,
    }
    return GeneratedSequence(tokens, arrays, meta)
