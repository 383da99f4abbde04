"""The tokenizer networks' inputs: pieces summed in a first layer, and the shared sizes."""

from __future__ import annotations

from typing import cast

import torch
from torch import nn

from haoi_envs.geometry.rotations import axis_angle_to_matrix, matrix_to_rot6d, rot6d_to_matrix
from policies.tokenizer.errors import TokenizerInputError

TRANS_SCALE_M = 0.1
"""Translations enter and leave the networks divided by this (m), so they are near unit scale."""
ROT6D = 6
POSE6D = 90
NUM_POSE_AA = 45
NUM_KEYPOINT_VALUES = 63


Piece = list[tuple[torch.Tensor, torch.Tensor | None]]
"""One input of a network's first layer, as a sum of terms ``x[index]`` (``x`` when ``index`` is
``None``): a codebook table with token ids, per-object features with each frame's object, or a
dense (N, width) tensor. The first layer is applied to each table before gathering, so decoding
multiplies K or M rows instead of N, and no (N, sum of widths) input is concatenated."""


def apply_mlp(net: nn.Sequential, pieces: list[Piece]) -> torch.Tensor:
    """``net(cat(inputs, -1))`` for inputs given as :data:`Piece` s, in the concatenation order.

    Raises:
        TokenizerInputError: the pieces' widths do not add up to the first layer's input.
    """
    first = cast(nn.Linear, net[0])  # every mlp() begins with a Linear
    out: torch.Tensor = first.bias
    off = 0
    for piece in pieces:
        width = piece[0][0].shape[-1]
        w = first.weight[:, off : off + width]
        off += width
        for x, index in piece:
            y = nn.functional.linear(x, w)
            out = out + (y if index is None else y[index])
    if off != first.in_features:
        raise TokenizerInputError("pieces", f"widths add up to {off}, not {first.in_features}")
    return net[1:](out)


def placed_keypoints(local: torch.Tensor, rot6: torch.Tensor, tr: torch.Tensor) -> torch.Tensor:
    """Hands' keypoints ``local`` (N, 21, 3), m, in their own frames, rotated about the wrist
    (keypoint 0) by the 6D rotations (N, 6) and moved by ``tr`` (N, 3, units of TRANS_SCALE_M):
    (N, 63) in units of TRANS_SCALE_M. The hand model's global rotation and translation, without
    another pass through its kinematic chain."""
    root = local[:, :1]
    kp = (local - root) @ rot6d_to_matrix(rot6).transpose(-1, -2) + root
    return (kp / TRANS_SCALE_M + tr[:, None]).reshape(len(tr), -1)


def aa_to_6d(aa: torch.Tensor) -> torch.Tensor:
    return matrix_to_rot6d(axis_angle_to_matrix(aa))
