"""The single-codebook tokenizer: one token <s> per frame for the whole hand and J.

The evaluation's T2M-GPT-like baseline (``TokenizerConfig(variant="single")``): where the paper's
tokenizer splits a frame into <g, l, r, j> with a codebook each, this one quantises one latent of
everything with one codebook,

    z_s = E_s(R, P, T, K(R, P, T), J, o) -> s;   (R, P, T, J) = D(s, o)

so a K-entry codebook can tell at most K frames of an object apart, against K^4 for the
hierarchy. The hand is coded in the object frame (there is no <j> whose decoded motion the
articulated frame could undo), its translation from the grasp anchor (``anchor_translation``),
and J is decoded from <s> by a head of its own. The objective is the hierarchical model's
(:func:`~policies.tokenizer.objective.tokenizer_objective`) without the refinement term: the
decoded hand's rigid and posed meshes, penetration, J and commitment. Everything that reads a
tokenizer (encoding with the search, decoding, the language model's soft tokens, the metrics)
reads this one through the :class:`~policies.tokenizer.model.TokenizerModel` interface (its
branches are the one <s>).
"""

from __future__ import annotations

import torch
from torch import nn

from haoi_envs.geometry.rotations import matrix_to_rot6d
from haoi_envs.hand import ManoLikeHand
from policies.tokenizer.config import TokenizerConfig
from policies.tokenizer.errors import TokenizerInputError
from policies.tokenizer.frames import FrameBatch
from policies.tokenizer.intermediates import CoarseHand, FinalHand, TokenPass
from policies.tokenizer.joint_frame import JointContext
from policies.tokenizer.mlp import mlp
from policies.tokenizer.model import TokenizerModel
from policies.tokenizer.object_features import ObjectFeatureCache
from policies.tokenizer.pieces import (
    NUM_KEYPOINT_VALUES,
    POSE6D,
    ROT6D,
    TRANS_SCALE_M,
    Piece,
    aa_to_6d,
    apply_mlp,
    placed_keypoints,
)
from policies.tokenizer.point_encoder import PointEncoder
from policies.tokenizer.quantizer import VectorQuantizer
from policies.tokenizer.search import search_token

TOKEN = "s"
"""The one token's name."""


class SingleCodebookModel(TokenizerModel):
    """The tokenizer network of the ``"single"`` variant (see the module docstring).

    Args:
        config: a :class:`TokenizerConfig` whose variant is ``"single"``.

    Raises:
        TokenizerInputError: another variant.
    """

    coarse_tokens = (TOKEN,)

    def __init__(self, config: TokenizerConfig):
        if not config.single:
            raise TokenizerInputError(
                "variant", f"SingleCodebookModel codes the 'single' variant, got {config.variant!r}"
            )
        nn.Module.__init__(self)
        c = self.config = config
        d, h, L, F = c.codebook_dim, c.hidden_dim, c.num_layers, c.point_feature_dim
        self.hand = ManoLikeHand()
        self.point_encoder = PointEncoder(F)
        kp = NUM_KEYPOINT_VALUES if c.keypoint_input else 0
        j_in = 1 if c.joint_axis_frame else 3
        self.enc_s = mlp(ROT6D + POSE6D + 3 + kp + j_in + F, h, d, L, out_norm=c.latent_norm)
        self.dec_s = mlp(d + F, h, ROT6D + 3 + POSE6D, L)
        self.dec_j = mlp(d, h, j_in, 1)
        vq = VectorQuantizer(c.codebook_size, d, c.beta, c.ema, c.ema_decay,
                             c.dead_code_threshold, c.dead_code_every)  # fmt: skip
        self.codebooks = nn.ModuleDict({TOKEN: vq})
        eye6 = matrix_to_rot6d(torch.eye(3))
        self.register_buffer("eye6", eye6, persistent=False)
        self.register_buffer("eye_pose6", eye6.repeat(15), persistent=False)
        self._feature_cache = ObjectFeatureCache()

    @property
    def articulated(self) -> bool:
        """Always ``False``: the hand is coded in the object frame."""
        return False

    def _branches(self) -> dict[str, tuple[str, ...]]:
        return {TOKEN: (TOKEN,)}

    def _coarse(self, zq: dict[str, Piece], feat: Piece) -> CoarseHand:
        """D: the whole hand of <s> (rotation, translation from the anchor, pose)."""
        out = apply_mlp(self.dec_s, [zq[TOKEN], feat])
        rot6 = out[:, :ROT6D] + self.eye6
        tr = out[:, ROT6D : ROT6D + 3]
        return CoarseHand(rot6, tr, out[:, ROT6D + 3 :] + self.eye_pose6)

    def _final_params(
        self,
        zq: dict[str, Piece],
        feat: Piece,
        coarse: CoarseHand,
        ctx: JointContext,
        jv: torch.Tensor | None = None,
    ) -> FinalHand:
        """The decoded hand in the object frame (the coarse hand is final) and J."""
        trans = coarse.tr * TRANS_SCALE_M + ctx.anchor
        if jv is None:
            jv = self._decode_joint(zq[TOKEN], ctx)
        return FinalHand(coarse.rot6, trans, coarse.rot6, coarse.pose6, trans, jv)

    def _tokens(self, b: FrameBatch, decode: bool = True, search: int = 1) -> TokenPass:
        feat = self._object_piece(b.object_index, b.objects)
        assert b.joint is not None, "FrameBatch.__post_init__ fills it"
        ctx = JointContext.of(b.objects, b.object_index, b.joint, self.config.anchor_translation)
        rot6, pose6 = aa_to_6d(b.rot), aa_to_6d(b.pose.view(-1, 15, 3)).reshape(-1, POSE6D)
        tr = (b.trans - ctx.anchor) / TRANS_SCALE_M
        parts = [rot6, pose6, tr]
        if self.config.keypoint_input:
            parts.append(placed_keypoints(self._local_keypoints(pose6), rot6, tr))
        parts.append(self._joint_input(b.joint_vec, ctx))
        z = apply_mlp(self.enc_s, [[(torch.cat(parts, -1), None)], feat])
        commits: dict[str, torch.Tensor] = {}
        dense, ids = self._quantize(z, (TOKEN,), commits)
        zq = {TOKEN: self._quantized((TOKEN,), dense, ids)}
        idx = {TOKEN: ids[0]}
        coarse = self._coarse(zq, feat) if decode else None
        if search > 1:
            shape = self._shape(b)
            target = self.hand.keypoints(b.rot, b.pose, b.trans, shape)
            idx[TOKEN] = search_token(self, idx, TOKEN, z, search, feat, ctx, target, shape)
        return TokenPass(zq, idx[TOKEN][:, None], coarse, ctx, feat, commits)
