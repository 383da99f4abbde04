"""Decoding tokens (and a language model's soft latents) back into hands and J."""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch

from policies.tokenizer.errors import TokenizerInputError
from policies.tokenizer.frames import ObjectBank
from policies.tokenizer.joint_frame import JointContext

if TYPE_CHECKING:
    from policies.tokenizer.model import TokenizerModel, TokenizerOutput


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
