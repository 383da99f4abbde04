"""One sequence through the tokenizer: its tokens, its reconstruction, errors and a video.

The video puts the recorded sequence (left) beside the one decoded from its tokens (right), both
replayed kinematically in the MuJoCo scene: the decoded MANO parameters are projected onto the
hand's hinges (:func:`~haoi_envs.hand.params_to_qpos`) and the decoded J sets the moved joint.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, replace

import numpy as np
import torch

from haoi_envs.data.schema import SequenceRecord
from policies.tokenizer.config import DEFAULT_SEARCH
from policies.tokenizer.tokenizer import DecodedFrames, Tokenizer


@dataclass(frozen=True)
class SequenceReconstruction:
    """A sequence encoded and decoded.

    Attributes:
        tokens: (T, n_tokens) int64 tokens.
        decoded: the decoded frames.
        mpjpe_mm: (T,) keypoint error of each frame, mm.
        joint_error: (T,) |J_hat - J| of each frame, rad or m (``None`` without <j>).
        joint_unit: ``"deg"`` or ``"mm"`` (how :meth:`summary` reports the joint error).
    """

    tokens: torch.Tensor
    decoded: DecodedFrames
    mpjpe_mm: np.ndarray
    joint_error: np.ndarray | None
    joint_unit: str

    def summary(self) -> str:
        """One line: frames, mean MPJPE and joint error."""
        s = f"{len(self.mpjpe_mm)} frames, MPJPE {self.mpjpe_mm.mean():.1f} mm"
        if self.joint_error is not None:
            scale = 180 / np.pi if self.joint_unit == "deg" else 1000.0
            s += f", joint error {scale * self.joint_error.mean():.2f} {self.joint_unit}"
        return s


def reconstruct_sequence(
    tok: Tokenizer, record: SequenceRecord, obj, search: int = DEFAULT_SEARCH
) -> SequenceReconstruction:
    """Encodes and decodes one recorded sequence and measures the errors.

    Args:
        tok: the tokenizer.
        record: the sequence (``HaoiLangDataset.record(i)``).
        obj: its object (``HaoiLangDataset.object(i)``).
        search: the encoder's candidates per searched token (``Tokenizer.encode``).
    """
    frames = {
        "hand_rot": record.hand_rot,
        "hand_pose": record.hand_pose,
        "hand_trans": record.hand_trans,
        "hand_shape": record.hand_shape,
        "object_J": record.object_J,
        "object_q": record.object_q,
    }
    tokens = tok.encode(frames, obj, joint=int(record.joint), search=search)
    shape = torch.as_tensor(np.array(record.hand_shape, dtype=np.float32))
    dec = tok.decode(tokens, obj, shape, joint=int(record.joint))

    def t(a: np.ndarray) -> torch.Tensor:
        return torch.as_tensor(np.array(a, dtype=np.float32), device=tok.device)

    with torch.no_grad():
        gt = tok.model.hand(t(record.hand_rot), t(record.hand_pose), t(record.hand_trans),
                            shape.to(tok.device)).keypoints.cpu()  # fmt: skip
    mpjpe = 1000 * (dec.keypoints - gt).norm(dim=-1).mean(-1).numpy()
    jerr = None
    if dec.joint_vec is not None:
        jerr = (dec.joint_vec - t(record.object_J).cpu()).norm(dim=-1).numpy()
    unit = "deg" if obj.joints[int(record.joint)].type == "revolute" else "mm"
    return SequenceReconstruction(tokens, dec, mpjpe, jerr, unit)


def decoded_record(record: SequenceRecord, obj, rec: SequenceReconstruction) -> SequenceRecord:
    """The record with its hand (and moved joint, if <j> is present) replaced by the decoded."""
    from haoi_envs.hand import params_to_qpos

    d = rec.decoded
    qpos = params_to_qpos(d.rot.numpy(), d.trans.numpy(), d.pose.numpy(), clip=True)
    q = np.array(record.object_q, dtype=np.float64)
    if d.joint_vec is not None:
        j = int(record.joint)
        axis = obj.joint_axis_world(j, None)
        lo, hi = obj.joint_ranges[j]
        q[:, j] = np.clip(d.joint_vec.numpy().astype(np.float64) @ axis, lo, hi)
    kp = d.keypoints.numpy()
    return replace(record, hand_qpos=qpos, object_q=q, keypoints=kp)


def render_reconstruction(
    record: SequenceRecord,
    obj,
    rec: SequenceReconstruction,
    path: str | os.PathLike,
    width: int = 360,
    fps: int = 25,
) -> str:
    """Writes the recorded sequence beside its reconstruction (MP4 or GIF); returns the path."""
    from haoi_envs.data.replay import caption_lines, draw_caption, replay_frames, write_video

    left = replay_frames(record, width=width, caption=False)
    right = replay_frames(decoded_record(record, obj, rec), width=width, caption=False)
    texts = (("recorded", record.caption), ("from tokens", rec.summary()))
    lines = max(caption_lines(width, *t) for t in texts)  # one band height for both sides
    left = draw_caption(left, *texts[0], lines=lines)
    right = draw_caption(right, *texts[1], lines=lines)
    return write_video(path, np.concatenate([left, right], axis=2), fps=fps)
