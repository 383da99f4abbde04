"""The encoder's search (analysis by synthesis): among a latent's nearest codebook entries, the
one whose decoded hand is nearest the frame's.

The nearest entry of a latent is not always the entry whose decoded hand is nearest, so
``TokenizerModel.encode(batch, search=k)`` decodes the ``k`` entries nearest z_g and keeps the
one whose keypoints are nearest the frame's, then does the same for the first refinement token
given that <g>. Since the nearest entry is among the candidates, no frame is reconstructed worse
than with the nearest entries.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from policies.tokenizer.intermediates import CoarseHand, Encoded
from policies.tokenizer.joint_frame import JointContext
from policies.tokenizer.pieces import Piece, apply_mlp

if TYPE_CHECKING:
    from policies.tokenizer.frames import FrameBatch
    from policies.tokenizer.model import TokenizerModel

SEARCH_CHUNK = 16384
"""Candidate rows decoded at once by the encoder's search (bounds its memory)."""


def search_indices(
    model: TokenizerModel,
    b: FrameBatch,
    idx: dict[str, torch.Tensor],
    enc: Encoded,
    z_r: torch.Tensor | None,
    k: int,
    feat: Piece,
    ctx: JointContext,
) -> dict[str, torch.Tensor]:
    """The encoder's search of one batch: <g>, then the first refinement token given it.

    Args:
        model: the tokenizer network.
        b: the N frames (their keypoints are the search's target).
        idx: token name -> (N,) nearest-entry ids of the frames.
        enc: the encoded hand (:func:`~policies.tokenizer.encoding.encode_hand`).
        z_r: (N, d) E_r's latent (``None`` without refinement tokens).
        k: candidates per searched token.
        feat: the object features.
        ctx: the frames' moved joints.

    Returns:
        ``idx`` with the searched ids (with ``residual_encoder`` every refinement token follows
        the chosen <g>'s coarse hand).
    """
    c = model.config
    idx = dict(idx)
    shape = model._shape(b)
    target = model.hand.keypoints(b.rot, b.pose, b.trans, shape)
    idx["g"] = search_token(model, idx, "g", enc["g"], k, feat, ctx, target, shape, enc)
    if c.num_refine:
        assert z_r is not None, "num_refine: the pass encodes z_r"
        r1 = c.token_names[2]
        if c.residual_encoder:  # E_r again, for the chosen <g>'s coarse hand
            chosen = model._coarse(model._pieces(idx), feat)
            z_r, ids = refine_tokens(model, enc["hand"], enc["kp"], chosen, feat)
            idx.update(ids)
        idx[r1] = search_token(model, idx, r1, z_r, k, feat, ctx, target, shape)
    return idx


def search_token(
    model: TokenizerModel,
    cols: dict[str, torch.Tensor],
    token: str,
    z: torch.Tensor,
    k: int,
    feat: Piece,
    ctx: JointContext,
    target: torch.Tensor,
    shape: torch.Tensor | None,
    enc: Encoded | None = None,
) -> torch.Tensor:
    """Of the ``k`` entries nearest the latent ``z`` (N, d) in the codebook of ``token``, the one
    whose decoded keypoints are nearest ``target`` (N, 21, 3), m.

    The other tokens stay as in ``cols`` (token name -> (N,) ids), except that with
    ``residual_encoder`` each <g> candidate gets the refinement tokens E_r gives for its own
    coarse hand (from ``enc``, the encoded hand). Frames are tried in chunks of
    :data:`SEARCH_CHUNK` candidate rows.

    Returns:
        (N,) the chosen ids of ``token``.
    """
    c = model.config
    cand = model.codebook(token).nearest_k(z, k)  # (N, k)
    zq_frames = model._pieces(cols)
    # D_j reads only <j>, D_g and D_l no refinement token: what they decode per frame is
    # shared by the frame's candidates.
    jv = model._decode_joint(zq_frames["j"], ctx) if "j" in zq_frames else None
    fixed = None if token in model.coarse_tokens else model._coarse(zq_frames, feat)
    chosen = []
    step = max(1, SEARCH_CHUNK // k)
    for s in range(0, len(z), step):
        rows = torch.arange(s, min(len(z), s + step), device=z.device).repeat_interleave(k)
        trial = {n: col[rows] for n, col in cols.items()}
        trial[token] = cand[s : s + step].reshape(-1)
        zq = model._pieces(trial)
        f: Piece = [(x[rows], None) if i is None else (x, i[rows]) for x, i in feat]
        cx = ctx.take(rows)
        if fixed is None:
            coarse = model._coarse(zq, f)
            if token == "g" and c.residual_encoder and c.num_refine:
                assert enc is not None, "the <g> search is given the encoded hand"
                kp = None if enc["kp"] is None else enc["kp"][rows]
                trial.update(refine_tokens(model, enc["hand"][rows], kp, coarse, f)[1])
                zq = model._pieces(trial)
        else:
            coarse = fixed.take(rows)
        jv_rows = None if jv is None else jv[rows]
        final = model._final_params(zq, f, coarse, cx, jv_rows)
        kp = model.hand.keypoints(
            final.rot6, final.pose6, final.trans, None if shape is None else shape[rows]
        )
        err = (kp - target[rows]).norm(dim=-1).mean(-1).view(-1, k)  # (n, k) m
        chosen.append(cand[s : s + step].gather(1, err.argmin(1, keepdim=True))[:, 0])
    return torch.cat(chosen)


def refine_tokens(
    model: TokenizerModel,
    hand: torch.Tensor,
    kp: torch.Tensor | None,
    coarse: CoarseHand,
    feat: Piece,
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """E_r's latent (N, d) of the hand (N, 99, keypoints ``kp``) given its coarse hand (what E_r
    reads with ``residual_encoder``), and its nearest refinement tokens (token name -> (N,) ids).
    """
    names = model.config.token_names[2 : 2 + model.config.num_refine]
    z_r = apply_mlp(model.enc_r, [[(model._refine_input(hand, kp, coarse), None)], feat])
    _, ids = model._quantize(z_r, names, {})
    return z_r, dict(zip(names, ids, strict=True))
