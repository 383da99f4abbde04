"""Decoding tokens (and a language model's soft latents) back into hands and J.

The decoders follow the paper's factorisation (see :mod:`policies.tokenizer.model`):

    (R', T') = D_g(g, j, o);  P = D_l(g, l, j, o);  (dR, dP, dT) = D_r(g, l, r, j, o);  J = D_j(j)
    final = M(J) (dR . R', P + dP, T' + dT)

:func:`refine` composes D_r with the coarse hand, :func:`final_hand` takes the result (and the
coarse hand) into the object frame; :func:`decode_tokens` and :func:`decode_latents` run them
from tokens or dense latents.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from haoi_envs.geometry.rotations import matrix_to_rot6d, rot6d_to_matrix
from policies.tokenizer.errors import TokenizerInputError
from policies.tokenizer.frames import ObjectBank
from policies.tokenizer.intermediates import CoarseHand, FinalHand, RefinedHand
from policies.tokenizer.joint_frame import JointContext
from policies.tokenizer.pieces import POSE6D, ROT6D, TRANS_SCALE_M, Piece, apply_mlp

if TYPE_CHECKING:
    from policies.tokenizer.model import TokenizerModel, TokenizerOutput


def refine(
    model: TokenizerModel, zq: dict[str, Piece], feat: Piece, coarse: CoarseHand
) -> RefinedHand:
    """D_r composed with the coarse hand (the coarse hand itself without refinement tokens).

    Args:
        model: the tokenizer network.
        zq: the quantised latents per branch (:meth:`TokenizerModel._pieces`).
        feat: the object features.
        coarse: D_g and D_l's hand (:meth:`TokenizerModel._coarse`).

    Returns:
        The refined hand in the tokenised frame.
    """
    if not model.config.num_refine:
        return RefinedHand(coarse.rot6, coarse.pose6, coarse.tr)
    jz = [zq["j"]] if model.config.has_joint else []
    r = apply_mlp(model.dec_r, [zq["g"], zq["l"], zq["r"], *jz, feat])
    d_rot = rot6d_to_matrix(r[:, :ROT6D] + model.eye6)
    rot6 = matrix_to_rot6d(d_rot @ rot6d_to_matrix(coarse.rot6))
    return RefinedHand(rot6, coarse.pose6 + r[:, ROT6D : ROT6D + POSE6D], coarse.tr + r[:, -3:])


def final_hand(
    model: TokenizerModel,
    zq: dict[str, Piece],
    feat: Piece,
    coarse: CoarseHand,
    ctx: JointContext,
    jv: torch.Tensor | None = None,
) -> FinalHand:
    """Refines and decodes J: the coarse and final hands in the object frame, and J.

    With ``articulated_frame`` both hands are moved by M(J) of the decoded J (detached: the
    frame the encoder used).

    Args:
        model: the tokenizer network.
        zq: the quantised latents per branch.
        feat: the object features.
        coarse: D_g and D_l's hand.
        ctx: the frames' moved joints (the anchor of the translations).
        jv: (N, 3) J already decoded from ``zq["j"]``, rad or m (``None``: decode it here).

    Returns:
        The hands (translations in m) and J.
    """
    rot6, pose6, tr = model._refine(zq, feat, coarse)
    c_rot6, c_trans = coarse.rot6, coarse.tr * TRANS_SCALE_M + ctx.anchor
    trans = tr * TRANS_SCALE_M + ctx.anchor
    if jv is None and model.config.has_joint:
        jv = model._decode_joint(zq["j"], ctx)
    if model.articulated:
        assert jv is not None, "articulated implies has_joint"
        motion = ctx.motion(jv.detach())  # the frame the encoder used (see token_pass)
        c_rot6, c_trans = motion.from_rest(c_rot6, c_trans)
        rot6, trans = motion.from_rest(rot6, trans)
    return FinalHand(c_rot6, c_trans, rot6, pose6, trans, jv)


@torch.no_grad()
def decode_tokens(
    model: TokenizerModel,
    tokens: torch.Tensor,
    object_index: torch.Tensor,
    objects: ObjectBank,
    shape: torch.Tensor | None = None,
    joint: torch.Tensor | None = None,
) -> TokenizerOutput:
    """Reconstructs N frames from their tokens.

    Args:
        tokens: (N, n_tokens) integer tokens.
        object_index: (N,) index into ``objects``.
        objects: the object bank.
        shape: (N, 10) or (10,) hand shape, or ``None`` (mean shape).
        joint: (N,) int64 moved joint of each frame within its object (``None``: joint 0).

    Raises:
        TokenizerInputError: wrong token shape, dtype or range, or a joint index that is
            not one of its object's.
    """
    c = model.config
    n_tok = len(c.token_names)
    if not isinstance(tokens, torch.Tensor) or tokens.ndim != 2 or tokens.shape[1] != n_tok:
        got = tuple(tokens.shape) if isinstance(tokens, torch.Tensor) else type(tokens)
        raise TokenizerInputError(
            "tokens", f"expected (N, {n_tok}) for variant {c.variant!r} "
            f"{list(c.token_names)}, got {got}"
        )  # fmt: skip
    dev = model.eye6.device
    tokens = tokens.to(dev)
    object_index = object_index.to(dev)
    if joint is None:
        joint = torch.zeros_like(object_index)
    else:
        joint = joint.to(dev)
        if tuple(joint.shape) != tuple(object_index.shape) or joint.dtype.is_floating_point:
            raise TokenizerInputError("joint", f"expected ({len(object_index)},) integers")
        objects.check_joints(object_index, joint)
    zq = model._pieces(dict(zip(c.token_names, tokens.unbind(-1), strict=True)))
    feat = model._object_piece(object_index, objects)
    if shape is not None and not bool(shape.any()):
        shape = None
    ctx = JointContext.of(objects, object_index, joint, c.anchor_translation)
    coarse = model._coarse(zq, feat)
    sh = None if shape is None else shape.to(dev)
    return model._finish(zq, feat, coarse, ctx, sh, tokens.long())


def decode_latents(
    model: TokenizerModel,
    latents: dict[str, torch.Tensor],
    object_index: torch.Tensor,
    objects: ObjectBank,
    joint: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """Differentiable decoding of dense quantised latents (no hand mesh).

    A language model's soft tokens (the expected codebook vector under its softmax) decode
    through here, so a loss on the decoded hand and J reaches the model's logits; the
    tokenizer's own weights may stay frozen.

    Args:
        latents: token name (``config.token_names``) -> (N, codebook_dim) latent.
        object_index: (N,) index into ``objects``.
        objects: the object bank.
        joint: (N,) int64 moved joint of each frame within its object.

    Returns:
        ``(rot6d (N, 6), trans (N, 3) m, joint_vec (N, 3) or None)`` in the object frame.

    Raises:
        TokenizerInputError: a token name missing from ``latents``.
    """
    c = model.config
    missing = [n for n in c.token_names if n not in latents]
    if missing:
        raise TokenizerInputError("latents", f"missing {missing} of {list(c.token_names)}")
    zq = model._dense_pieces(latents)
    dev = model.eye6.device
    with torch.no_grad():  # cached per object outside training
        feat = model._object_piece(object_index.to(dev), objects)
    ctx = JointContext.of(objects, object_index.to(dev), joint.to(dev), c.anchor_translation)
    coarse = model._coarse(zq, feat)
    f = model._final_params(zq, feat, coarse, ctx)
    return f.rot6, f.trans, f.joint_vec
