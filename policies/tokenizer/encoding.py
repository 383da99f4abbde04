"""The hierarchical tokenizer's encoding pass: frames to quantised latents and tokens.

For N frames, conditioned on the object feature ``o`` (see :mod:`policies.tokenizer.model`):

    z_j = E_j(J) -> j;  (R', T') = M(J^)^-1 (R, T)  (the decoded J^, with ``articulated_frame``)
    z_g = E_g(R', T', K(R', 0, T'), o) -> g;  z_l = E_l(P, K(I, P, 0), o) -> l
    z_r = E_r(R', P, T', K(R', P, T'), o) -> r  (+ the detached coarse hand with
                                                  ``residual_encoder``)

each quantised by its codebook (z_r by ``num_refine`` residual stages), then, with a search,
<g> and the first refinement token chosen by decoding (:mod:`policies.tokenizer.search`).
Translations enter the encoders from the anchor, in units of ``TRANS_SCALE_M``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from policies.tokenizer.config import TokenizerConfig
from policies.tokenizer.frames import FrameBatch
from policies.tokenizer.intermediates import CoarseHand, Encoded, TokenPass
from policies.tokenizer.joint_frame import JointContext, JointMotion
from policies.tokenizer.pieces import (
    NUM_KEYPOINT_VALUES,
    POSE6D,
    TRANS_SCALE_M,
    Piece,
    aa_to_6d,
    apply_mlp,
    placed_keypoints,
)
from policies.tokenizer.search import search_indices

if TYPE_CHECKING:
    from policies.tokenizer.model import TokenizerModel


def encode_hand(
    model: TokenizerModel,
    b: FrameBatch,
    feat: Piece,
    motion: JointMotion | None,
    anchor: torch.Tensor,
) -> Encoded:
    """E_g and E_l: latents of g and l, and the hand in the tokenised frame.

    Args:
        model: the tokenizer network.
        b: N frames.
        feat: the object features (:meth:`TokenizerModel._object_piece`).
        motion: the joint motion into whose rest frame the hand is taken (``None``: the
            object frame).
        anchor: (N, 3) origin of the tokenised translation in that frame, m.

    Returns:
        The latents (N, d), the hand (N, 99: 6D R, 6D P, T in units of ``TRANS_SCALE_M``) and,
        with ``keypoint_input``, its keypoints (N, 63, same units).
    """
    rot6, pose6 = aa_to_6d(b.rot), aa_to_6d(b.pose.view(-1, 15, 3)).reshape(-1, POSE6D)
    trans = b.trans
    if motion is not None:
        rot6, trans = motion.to_rest(rot6, trans)
    tr = (trans - anchor) / TRANS_SCALE_M
    g_in, l_in = [rot6, tr], [pose6]
    kp = None
    if model.config.keypoint_input:
        n = len(tr)
        local = model._local_keypoints(pose6)
        rest = model._local_keypoints(model.eye_pose6[None]).expand(n, -1, -1)
        g_in.append(placed_keypoints(rest, rot6, tr))  # the rigid hand M(R, 0, T)
        l_in.append(local.reshape(n, NUM_KEYPOINT_VALUES) / TRANS_SCALE_M)
        kp = placed_keypoints(local, rot6, tr)  # M(R, P, T), for E_r
    return {
        "g": apply_mlp(model.enc_g, [[(torch.cat(g_in, -1), None)], feat]),
        "l": apply_mlp(model.enc_l, [[(torch.cat(l_in, -1), None)], feat]),
        "hand": torch.cat([rot6, pose6, tr], -1),
        "kp": kp,
    }


def refine_input(
    config: TokenizerConfig,
    hand: torch.Tensor,
    kp: torch.Tensor | None,
    coarse: CoarseHand | None,
) -> torch.Tensor:
    """E_r's input (N, 99 + 99 with ``residual_encoder`` + 63 with ``keypoint_input``).

    Args:
        config: the tokenizer's configuration.
        hand: (N, 99) the hand in the tokenised frame (:func:`encode_hand`).
        kp: (N, 63) its keypoints (``keypoint_input``), units of ``TRANS_SCALE_M``.
        coarse: the coarse hand of the quantised <g>, <l> (``residual_encoder``; detached
            here).

    Returns:
        The hand, then the coarse hand, then the keypoints, concatenated.
    """
    parts = [hand]
    if config.residual_encoder:
        assert coarse is not None, "residual_encoder: token_pass decodes the coarse hand"
        parts.append(torch.cat([coarse.rot6, coarse.pose6, coarse.tr], -1).detach())
    if config.keypoint_input:
        assert kp is not None, "keypoint_input: encode_hand gives the keypoints"
        parts.append(kp)
    return torch.cat(parts, -1)


def token_pass(
    model: TokenizerModel, b: FrameBatch, decode: bool = True, search: int = 1
) -> TokenPass:
    """Encode and quantise: quantised latents, indices, coarse hand, context, commitments.

    Args:
        model: the tokenizer network.
        b: N frames (on the model's device).
        decode: also run D_g and D_l (the coarse hand); without it (encoding only) they run
            only if the refinement encoder needs them.
        search: candidates per searched token (see :meth:`TokenizerModel.encode`); above 1 only
            ``indices`` reflects the search (the other outputs are of the nearest entries).

    Returns:
        The pass's results.
    """
    c = model.config
    feat = model._object_piece(b.object_index, b.objects)
    assert b.joint is not None, "FrameBatch.__post_init__ fills it"
    ctx = JointContext.of(b.objects, b.object_index, b.joint, c.anchor_translation)
    commits: dict[str, torch.Tensor] = {}
    zq: dict[str, Piece] = {}
    idx: dict[str, torch.Tensor] = {}

    def quantize(name: str, z: torch.Tensor, names: tuple[str, ...]) -> None:
        dense, ids = model._quantize(z, names, commits)
        zq[name] = model._quantized(names, dense, ids)
        idx.update(zip(names, ids, strict=True))

    motion = None
    if c.has_joint:
        z_j = apply_mlp(model.enc_j, [[(model._joint_input(b.joint_vec, ctx), None)]])
        quantize("j", z_j, ("j",))
        if model.articulated:
            # The rest frame of the *decoded* J, which decoding reapplies exactly, so the
            # quantisation error of <j> does not move the hand.
            motion = ctx.motion(model._decode_joint(zq["j"], ctx).detach())
    enc = model._encode_hand(b, feat, motion, ctx.anchor)
    quantize("g", enc["g"], ("g",))
    quantize("l", enc["l"], ("l",))
    need = decode or (c.num_refine and c.residual_encoder)
    coarse = model._coarse(zq, feat) if need else None
    z_r = None
    if c.num_refine:
        r_in = model._refine_input(enc["hand"], enc["kp"], coarse)
        z_r = apply_mlp(model.enc_r, [[(r_in, None)], feat])
        quantize("r", z_r, c.token_names[2 : 2 + c.num_refine])
    if search > 1:
        idx = search_indices(model, b, idx, enc, z_r, search, feat, ctx)
    indices = torch.stack([idx[n] for n in c.token_names], -1)
    return TokenPass(zq, indices, coarse, ctx, feat, commits)
