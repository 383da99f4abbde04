"""L_temp, the paper's pose-consistency term, through the frozen tokenizer's decoders.

For consecutive output keyframes i-1, i of one example, with the hand's rotation R and
translation T and the moved joint's J decoded from the model's *soft* tokens (the expected
codebook vector under the softmax over each column's range, so the term is differentiable in the
logits):

* revolute joint: ``arccos((tr(dR_J dR_R^T) - 1) / 2)`` with ``dR_J = Rod(J_i) Rod(J_{i-1})^T``
  and ``dR_R = R_i R_{i-1}^T`` (the angle between the joint's and the hand's rotation change);
* prismatic joint: ``|dJ_i - dT_i|`` in units of 10 cm (so both kinds are near the same scale).

The angle is computed as ``atan2(sin, cos)`` of ``M = dR_J dR_R^T`` (the same value as the
paper's arccos, without arccos's infinite slope at 0). The paper sums over transitions; this is
the mean over every transition of the batch (the same up to the sequence length, which does not
then weigh long sequences more).
"""

from __future__ import annotations

import torch

from haoi_envs.geometry.rotations import axis_angle_to_matrix, rot6d_to_matrix
from policies.lm.model import LMOutput
from policies.lm.vocab import Vocabulary

PRISMATIC_UNIT_M = 0.1
SQRT_EPS = 1e-12
JOINT_UNIT_RAD = 0.08726646
"""Unit of L_J's revolute errors: 5 degrees, the instructed-amount tolerance."""
JOINT_UNIT_M = 0.01
"""Unit of L_J's prismatic errors: 1 cm."""


def soft_latents(
    out: LMOutput,
    output_frames: torch.Tensor,
    codebooks: list[torch.Tensor],
    vocab: Vocabulary,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Expected codebook vectors of every output token, per frame and column.

    Args:
        out: the model's logits at its target positions (frame-major per example, each
            example's output closed by ``<HO>``).
        output_frames: (B, M) keyframe index of each output frame (-1 past the output).
        codebooks: per column, the (K, d) codebook table.
        vocab: the vocabulary.

    Returns:
        ``(latents (B, M, columns, d), valid (B, M) bool)``.
    """
    B, M = output_frames.shape
    n = vocab.columns
    K, d = codebooks[0].shape
    valid = output_frames >= 0
    counts = valid.sum(1)
    # Position of each logit row within its example's output.
    starts = torch.zeros(B + 1, dtype=torch.long, device=out.batch.device)
    starts[1:] = torch.bincount(out.batch, minlength=B).cumsum(0)
    pos = torch.arange(len(out.batch), device=out.batch.device) - starts[out.batch]
    keep = pos < counts[out.batch] * n  # drop the closing <HO>
    b, p = out.batch[keep], pos[keep]
    frame, col = p // n, p % n
    z = torch.zeros(B, M, n, d, device=out.logits.device, dtype=codebooks[0].dtype)
    logits = out.logits[keep]
    for c in range(n):
        sel = col == c
        if sel.any():
            lo = vocab.offset(c)
            prob = torch.softmax(logits[sel, lo : lo + K].float(), -1)
            z[b[sel], frame[sel], c] = prob @ codebooks[c]
    return z, valid


def temporal_loss(
    rot6d: torch.Tensor,
    trans: torch.Tensor,
    joint_vec: torch.Tensor,
    valid: torch.Tensor,
    revolute: torch.Tensor,
) -> torch.Tensor:
    """Mean L_temp over the valid transitions.

    Args:
        rot6d: (B, M, 6) decoded hand rotations.
        trans: (B, M, 3) decoded hand translations, m.
        joint_vec: (B, M, 3) decoded J (axis * angle, rad; or axis * slide, m).
        valid: (B, M) bool, real output frames.
        revolute: (B,) bool, the moved joint's type.

    Returns:
        A scalar (0 without transitions).
    """
    pair = valid[:, 1:] & valid[:, :-1]
    if not bool(pair.any()):
        return rot6d.sum() * 0.0
    R = rot6d_to_matrix(rot6d)
    dR = R[:, 1:] @ R[:, :-1].transpose(-1, -2)
    RJ = axis_angle_to_matrix(joint_vec)
    dRJ = RJ[:, 1:] @ RJ[:, :-1].transpose(-1, -2)
    M = dRJ @ dR.transpose(-1, -2)
    cos = (M.diagonal(dim1=-2, dim2=-1).sum(-1) - 1) / 2
    w = torch.stack(
        [M[..., 2, 1] - M[..., 1, 2], M[..., 0, 2] - M[..., 2, 0], M[..., 1, 0] - M[..., 0, 1]], -1
    )
    sin = torch.sqrt(w.square().sum(-1) + SQRT_EPS) / 2
    ang = torch.atan2(sin, cos)  # = arccos((tr(M) - 1) / 2), stable near 0
    dJ = joint_vec[:, 1:] - joint_vec[:, :-1]
    dT = trans[:, 1:] - trans[:, :-1]
    lin = (dJ - dT).norm(dim=-1) / PRISMATIC_UNIT_M
    per = torch.where(revolute[:, None], ang, lin)
    return per[pair].mean()


def joint_value_loss(
    value: torch.Tensor, real: torch.Tensor, valid: torch.Tensor, revolute: torch.Tensor
) -> torch.Tensor:
    """L_J: the moved joint's value decoded from the soft tokens against the real one.

    The NLL scores every wrong <j> entry alike, whether it decodes 1 or 40 degrees off; this
    term weighs the error by how far the expected entry's joint value is from the real
    keyframe's, in units of the amount tolerance (:data:`JOINT_UNIT_RAD`, :data:`JOINT_UNIT_M`),
    as a smooth L1 (quadratic within one unit).

    Args:
        value: (B, M) decoded joint values along the axis, rad or m.
        real: (B, M) the real keyframes' joint values.
        valid: (B, M) bool, real output frames.
        revolute: (B,) bool, the moved joint's type.

    Returns:
        The mean over the valid frames (0 without any).
    """
    if not bool(valid.any()):
        return value.sum() * 0.0
    unit = torch.where(revolute[:, None], JOINT_UNIT_RAD, JOINT_UNIT_M).to(value.dtype)
    err = (value - real.to(value.dtype)) / unit
    return torch.nn.functional.smooth_l1_loss(err[valid], torch.zeros_like(err[valid]))
