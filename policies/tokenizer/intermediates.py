"""Named intermediate results of the tokenizer's steps (what its encoder and decoders pass on)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, TypedDict

import torch

from policies.tokenizer.joint_frame import JointContext
from policies.tokenizer.pieces import Piece


class Encoded(TypedDict):
    """The hand encoders' output for N frames (:func:`~policies.tokenizer.encoding.encode_hand`).

    Attributes:
        g: (N, d) latent of E_g.
        l: (N, d) latent of E_l.
        hand: (N, 99) the hand in the tokenised frame: 6D rotation, 6D pose, translation in units
            of ``TRANS_SCALE_M`` from the anchor.
        kp: (N, 63) its keypoints M(R, P, T) in units of ``TRANS_SCALE_M`` (``None`` without
            ``keypoint_input``).
    """

    g: torch.Tensor
    l: torch.Tensor  # noqa: E741 (the paper's token name)
    hand: torch.Tensor
    kp: torch.Tensor | None


class CoarseHand(NamedTuple):
    """D_g and D_l's hand in the tokenised frame.

    Attributes:
        rot6: (N, 6) rotation.
        tr: (N, 3) translation from the anchor, units of ``TRANS_SCALE_M``.
        pose6: (N, 90) pose.
    """

    rot6: torch.Tensor
    tr: torch.Tensor
    pose6: torch.Tensor

    def take(self, rows: torch.Tensor) -> CoarseHand:
        """The coarse hands of the frames ``rows`` (M,)."""
        return CoarseHand(self.rot6[rows], self.tr[rows], self.pose6[rows])


class RefinedHand(NamedTuple):
    """The coarse hand with D_r's refinement, in the tokenised frame.

    Attributes:
        rot6: (N, 6) rotation dR . R.
        pose6: (N, 90) pose P + dP.
        tr: (N, 3) translation T + dT from the anchor, units of ``TRANS_SCALE_M``.
    """

    rot6: torch.Tensor
    pose6: torch.Tensor
    tr: torch.Tensor


class FinalHand(NamedTuple):
    """The decoded hand in the object frame (metres) and J.

    Attributes:
        coarse_rot6: (N, 6) coarse rotation.
        coarse_trans: (N, 3) coarse translation, m.
        rot6: (N, 6) final rotation.
        pose6: (N, 90) final pose.
        trans: (N, 3) final translation, m.
        joint_vec: (N, 3) J, rad or m (``None`` without <j>).
    """

    coarse_rot6: torch.Tensor
    coarse_trans: torch.Tensor
    rot6: torch.Tensor
    pose6: torch.Tensor
    trans: torch.Tensor
    joint_vec: torch.Tensor | None


@dataclass(frozen=True)
class TokenPass:
    """One encoding pass (:func:`~policies.tokenizer.encoding.token_pass`).

    Attributes:
        zq: the quantised latents per branch (``g``, ``l``, ``r``, ``j``) as pieces.
        indices: (N, n_tokens) int64 tokens in ``config.token_names`` order.
        coarse: the coarse hand of the quantised latents (``None`` when not decoded).
        ctx: the frames' moved joints.
        feat: the object features.
        commits: commitment loss per codebook.
    """

    zq: dict[str, Piece]
    indices: torch.Tensor
    coarse: CoarseHand | None
    ctx: JointContext
    feat: Piece
    commits: dict[str, torch.Tensor]
