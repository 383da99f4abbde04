"""The hierarchical VQ-VAE <g, l, r, j>: encoders, codebooks and coarse-to-fine decoders.

Encoding (per frame, conditioned on the object's feature ``o`` from its canonical point cloud):

    z_j = E_j(J) -> j,  J^ = D_j(j)
    (R', T') = M(J^)^-1 (R, T)            the hand in the moved part's rest frame
    z_g = E_g(R', T', K(R', 0, T'), o) -> g,  z_l = E_l(P, K(I, P, 0), o) -> l
    z_r = E_r(R', P, T', K(R', P, T'), o) -> r   (+ sg[D_g(g, j, o), D_l(g, l, j, o)] if
                                                    residual_encoder)

each quantised by its codebook (z_r by ``num_refine`` residual stages). ``K`` is the 21
keypoints of the mean-shape hand (``keypoint_input``, on by default): the encoders see the
geometry that decoding is judged by, so latents near each other are hands near each other.
``M(J)`` is the rigid motion of the moved part at J (rotation about the joint axis, or a slide
along it). Taking it with the *decoded* J^ makes decoding reapply exactly the motion the
encoder undid, so the quantisation error of <j> does not move the hand, and a hand holding a
moving part keeps one <g> while <j> follows the joint. Decoding follows the paper's factorisation:

    (R', T') = D_g(g, j, o);  P = D_l(g, l, j, o);  (dR, dP, dT) = D_r(g, l, r, j, o);  J = D_j(j)
    final = M(J) (dR . R', P + dP, T' + dT)

``TokenizerConfig.articulated_frame=False`` drops M (the object frame throughout) and
``residual_encoder=True`` adds the coarse hand to E_r's input (the ablation rows).

Encoding may also search (``encode(batch, search=k)``, analysis by synthesis): the nearest
entry of a latent is not always the entry whose decoded hand is nearest, so the encoder decodes
the k entries nearest z_g and keeps the one whose keypoints are nearest the frame's, then does
the same for the first refinement token given that <g>. Since the nearest entry is among the
candidates, no frame is reconstructed worse than with the nearest entries.

The steps live beside this module: the encoding pass and the encoders' inputs in
:mod:`policies.tokenizer.encoding`, the search in :mod:`policies.tokenizer.search`, the residual
quantisation in :mod:`policies.tokenizer.quantizer`, the refinement and the final hand in
:mod:`policies.tokenizer.decoding`, their intermediate results in
:mod:`policies.tokenizer.intermediates`. :class:`TokenizerModel` holds the networks and the
steps a variant overrides (:class:`~policies.tokenizer.single_codebook.SingleCodebookModel`).

Rotations are decoded in the 6D form (the hand's P is 15 x 6 = 90 numbers, as in the paper);
``dR`` starts at the identity and ``dP``, ``dT`` at zero (the refinement head is zero-initialised).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import torch
from torch import nn

from haoi_envs.geometry.rotations import matrix_to_axis_angle, matrix_to_rot6d, rot6d_to_matrix
from haoi_envs.hand import ManoLikeHand
from policies.tokenizer.config import TokenizerConfig
from policies.tokenizer.decoding import decode_latents, decode_tokens, final_hand, refine
from policies.tokenizer.encoding import encode_hand, refine_input, token_pass
from policies.tokenizer.errors import TokenizerInputError
from policies.tokenizer.frames import FrameBatch, ObjectBank
from policies.tokenizer.intermediates import CoarseHand, Encoded, FinalHand, RefinedHand, TokenPass
from policies.tokenizer.joint_frame import JointContext, JointMotion, joint_motion
from policies.tokenizer.mlp import mlp
from policies.tokenizer.object_features import ObjectFeatureCache
from policies.tokenizer.objective import tokenizer_objective
from policies.tokenizer.pieces import (
    NUM_KEYPOINT_VALUES,
    NUM_POSE_AA,
    POSE6D,
    ROT6D,
    TRANS_SCALE_M,
    Piece,
    apply_mlp,
    placed_keypoints,
)
from policies.tokenizer.point_encoder import PointEncoder
from policies.tokenizer.quantizer import ResidualQuantized, VectorQuantizer, quantize_residual
from policies.tokenizer.search import SEARCH_CHUNK

_Context = JointContext  # the names the tests and older code import from here
_placed = placed_keypoints
_Encoded = Encoded
__all__ = [
    "NUM_KEYPOINT_VALUES", "NUM_POSE_AA", "POSE6D", "ROT6D", "SEARCH_CHUNK", "TRANS_SCALE_M",
    "JointMotion", "Piece", "TokenizerLoss", "TokenizerModel", "TokenizerOutput", "apply_mlp",
    "joint_motion",
]  # fmt: skip


@dataclass(frozen=True)
class TokenizerOutput:
    """What the tokenizer reconstructs for N frames (object frame, metres, radians).

    Attributes:
        indices: (N, n_tokens) int64 tokens in ``config.token_names`` order.
        coarse_rot6d: (N, 6) global rotation from D_g.
        coarse_trans: (N, 3) translation from D_g, m.
        local_pose6d: (N, 90) pose from D_l (6D per joint).
        rot6d: (N, 6) final rotation dR . R.
        pose6d: (N, 90) final pose P + dP.
        trans: (N, 3) final translation T + dT, m.
        joint_vec: (N, 3) decoded J, or ``None`` for variants without <j>.
        vertices: (N, 778, 3) final hand mesh, m.
        keypoints: (N, 21, 3) final MANO-21 keypoints, m.
    """

    indices: torch.Tensor
    coarse_rot6d: torch.Tensor
    coarse_trans: torch.Tensor
    local_pose6d: torch.Tensor
    rot6d: torch.Tensor
    pose6d: torch.Tensor
    trans: torch.Tensor
    joint_vec: torch.Tensor | None
    vertices: torch.Tensor
    keypoints: torch.Tensor

    @property
    def rot(self) -> torch.Tensor:
        """(N, 3) final global rotation, axis-angle, rad."""
        return matrix_to_axis_angle(rot6d_to_matrix(self.rot6d))

    @property
    def pose(self) -> torch.Tensor:
        """(N, 45) final pose, axis-angle per joint, rad."""
        n = self.pose6d.shape[0]
        return matrix_to_axis_angle(rot6d_to_matrix(self.pose6d.view(n, 15, 6))).reshape(n, 45)


@dataclass(frozen=True)
class TokenizerLoss:
    """The weighted objective and its unweighted terms.

    Attributes:
        total: scalar weighted sum (what is back-propagated).
        terms: scalar tensors ``global``, ``local``, ``refine``, ``penetration``, ``joint``,
            ``commit`` and ``commit_<codebook>`` (absent terms of a variant are left out).
    """

    total: torch.Tensor
    terms: dict[str, torch.Tensor]


class TokenizerModel(nn.Module):
    """The tokenizer network.

    Args:
        config: the :class:`TokenizerConfig`.
    """

    eye6: torch.Tensor
    eye_pose6: torch.Tensor
    coarse_tokens: tuple[str, ...] = ("g", "l")
    """The tokens D_g and D_l read (the encoder's search decodes the coarse hand again for a
    candidate of one of these, and reuses it for the others)."""

    def __init__(self, config: TokenizerConfig):
        super().__init__()
        c = self.config = config
        d, h, L, F = c.codebook_dim, c.hidden_dim, c.num_layers, c.point_feature_dim
        self.hand = ManoLikeHand()
        self.point_encoder = PointEncoder(F)
        ln = c.latent_norm
        kp = NUM_KEYPOINT_VALUES if c.keypoint_input else 0
        self.enc_g = mlp(ROT6D + 3 + kp + F, h, d, L, out_norm=ln)
        self.enc_l = mlp(POSE6D + kp + F, h, d, L, out_norm=ln)
        j_dim = d if c.has_joint else 0
        self.dec_g = mlp(d + j_dim + F, h, ROT6D + 3, L)
        self.dec_l = mlp(2 * d + j_dim + F, h, POSE6D, L)
        if c.num_refine:
            hand_dim = ROT6D + POSE6D + 3
            r_in = (2 * hand_dim if c.residual_encoder else hand_dim) + kp
            self.enc_r = mlp(r_in + F, h, d, L, out_norm=ln)
            self.dec_r = mlp(3 * d + j_dim + F, h, hand_dim, L, zero_last=True)
        if c.has_joint:
            j_in = 1 if c.joint_axis_frame else 3
            self.enc_j = mlp(j_in, h, d, 1, out_norm=ln)
            self.dec_j = mlp(d, h, j_in, 1)

        def vq() -> VectorQuantizer:
            return VectorQuantizer(c.codebook_size, d, c.beta, c.ema, c.ema_decay,
                                   c.dead_code_threshold, c.dead_code_every)  # fmt: skip

        self.codebooks = nn.ModuleDict({name: vq() for name in c.codebook_names})
        eye6 = matrix_to_rot6d(torch.eye(3))
        self.register_buffer("eye6", eye6, persistent=False)
        self.register_buffer("eye_pose6", eye6.repeat(15), persistent=False)
        self._feature_cache = ObjectFeatureCache()

    # ------------------------------------------------------------------ pieces
    @property
    def articulated(self) -> bool:
        """Whether the hand is tokenised in the moved part's rest frame (needs <j>)."""
        return self.config.has_joint and self.config.articulated_frame

    def codebook(self, token: str) -> VectorQuantizer:
        """The codebook of one token name (``"g"``, ``"l"``, ``"r1"`` ..., ``"j"``)."""
        book = self.codebooks["shared" if self.config.shared_codebook else token]
        return cast(VectorQuantizer, book)  # the ModuleDict holds only VectorQuantizers

    @property
    def _features(self) -> dict[int, torch.Tensor]:
        """The cached object features (bank object index -> (F,))."""
        return self._feature_cache.features

    def _object_piece(self, object_index: torch.Tensor, objects: ObjectBank) -> Piece:
        """The object feature input, cached per object outside training
        (:class:`~policies.tokenizer.object_features.ObjectFeatureCache`)."""
        cache = not (self.training or torch.is_grad_enabled())
        dev = self.eye6.device
        return self._feature_cache.piece(self.point_encoder, object_index, objects, dev, cache)

    def _joint_scale(self, revolute: torch.Tensor) -> torch.Tensor:
        """(N, 1) unit of each frame's J in the joint loss and the <j> branch's input."""
        c = self.config
        one = torch.ones(revolute.shape[0], 1, device=revolute.device)
        return torch.where(revolute[:, None], one * c.joint_unit_rad, one * c.joint_unit_m)

    def _joint_input(self, joint_vec: torch.Tensor, ctx: JointContext) -> torch.Tensor:
        """E_j's input: (N, 1) J along the joint axis, or (N, 3) J (see ``joint_axis_frame``).

        Prismatic J is rescaled to the revolute range, so both joint types fill the branch alike.
        """
        x = joint_vec * (self.config.joint_unit_rad / self._joint_scale(ctx.revolute))
        if self.config.joint_axis_frame:
            return (x * ctx.axis).sum(-1, keepdim=True)
        return x

    def _decode_joint(self, zq_j: Piece, ctx: JointContext) -> torch.Tensor:
        """D_j: (N, 3) J (rad or m) from the quantised <j> latent."""
        j = apply_mlp(self.dec_j, [zq_j]) / (self.config.joint_unit_rad
                                              / self._joint_scale(ctx.revolute))  # fmt: skip
        return ctx.axis * j if self.config.joint_axis_frame else j

    def _encode_hand(
        self, b: FrameBatch, feat: Piece, motion: JointMotion | None, anchor: torch.Tensor
    ) -> Encoded:
        """E_g and E_l (:func:`~policies.tokenizer.encoding.encode_hand`)."""
        return encode_hand(self, b, feat, motion, anchor)

    def _local_keypoints(self, pose6: torch.Tensor) -> torch.Tensor:
        """(N, 21, 3) keypoints of the mean-shape hand of pose (N, 90) in its own frame, m."""
        n = len(pose6)
        eye = self.eye6.expand(n, -1)
        return self.hand.keypoints(eye, pose6, torch.zeros(n, 3, device=pose6.device))

    def _quantize(
        self, z: torch.Tensor, names: tuple[str, ...], losses: dict[str, torch.Tensor]
    ) -> ResidualQuantized:
        """Quantises (N, d) latents with the codebooks ``names`` in turn (residual stages),
        adding the commitment losses to ``losses`` by codebook
        (:func:`~policies.tokenizer.quantizer.quantize_residual`)."""
        shared = self.config.shared_codebook
        stages = [("shared" if shared else n, self.codebook(n)) for n in names]
        return quantize_residual(stages, z, losses)

    def _coarse(self, zq: dict[str, Piece], feat: Piece) -> CoarseHand:
        """D_g and D_l: the coarse hand of the quantised latents."""
        jz = [zq["j"]] if self.config.has_joint else []
        g = apply_mlp(self.dec_g, [zq["g"], *jz, feat])
        p_loc = apply_mlp(self.dec_l, [zq["g"], zq["l"], *jz, feat]) + self.eye_pose6
        return CoarseHand(g[:, :ROT6D] + self.eye6, g[:, ROT6D:], p_loc)

    def _refine_input(
        self, hand: torch.Tensor, kp: torch.Tensor | None, coarse: CoarseHand | None
    ) -> torch.Tensor:
        """E_r's input (:func:`~policies.tokenizer.encoding.refine_input`)."""
        return refine_input(self.config, hand, kp, coarse)

    def _refine(self, zq: dict[str, Piece], feat: Piece, coarse: CoarseHand) -> RefinedHand:
        """D_r composed with the coarse hand (:func:`~policies.tokenizer.decoding.refine`)."""
        return refine(self, zq, feat, coarse)

    def _final_params(
        self,
        zq: dict[str, Piece],
        feat: Piece,
        coarse: CoarseHand,
        ctx: JointContext,
        jv: torch.Tensor | None = None,
    ) -> FinalHand:
        """The hands in the object frame, and J (:func:`~policies.tokenizer.decoding.final_hand`;
        ``jv``: (N, 3) J already decoded, or ``None``)."""
        return final_hand(self, zq, feat, coarse, ctx, jv)

    def _finish(
        self,
        zq: dict[str, Piece],
        feat: Piece,
        coarse: CoarseHand,
        ctx: JointContext,
        shape: torch.Tensor | None,
        indices: torch.Tensor,
    ) -> TokenizerOutput:
        """Refines, decodes J, and returns the hand of the tokens ``indices`` in the object
        frame."""
        f = self._final_params(zq, feat, coarse, ctx)
        final = self.hand(f.rot6, f.pose6, f.trans, shape)
        return TokenizerOutput(
            indices, f.coarse_rot6, f.coarse_trans, coarse.pose6, f.rot6, f.pose6, f.trans,
            f.joint_vec, final.vertices, final.keypoints,
        )  # fmt: skip

    def _branches(self) -> dict[str, tuple[str, ...]]:
        """The token columns each decoder input reads, by branch (``g``, ``l``, ``r``, ``j``;
        a variant's absent branches are left out)."""
        c = self.config
        groups = {"g": ("g",), "l": ("l",), "r": c.token_names[2 : 2 + c.num_refine]}
        if c.has_joint:
            groups["j"] = ("j",)
        return {key: names for key, names in groups.items() if names}

    def _pieces(self, cols: dict[str, torch.Tensor]) -> dict[str, Piece]:
        """The quantised latents of token columns (token name -> (N,) ids) as codebook tables
        with ids, grouped by branch (:meth:`_branches`)."""
        zq: dict[str, Piece] = {}
        for key, names in self._branches().items():
            books = [self.codebook(n) for n in names]
            zq[key] = [(q.embedding, q.check_indices(cols[n]))
                       for n, q in zip(names, books, strict=True)]  # fmt: skip
        return zq

    def _dense_pieces(self, latents: dict[str, torch.Tensor]) -> dict[str, Piece]:
        """Dense latents (token name -> (N, d)) grouped by branch, as :meth:`_pieces` groups
        ids."""
        return {key: [(latents[n], None) for n in names] for key, names in self._branches().items()}

    def _quantized(self, names: tuple[str, ...], dense: torch.Tensor, idx: list) -> Piece:
        """The quantised latent as a :data:`Piece`: dense in training (straight-through
        gradients), the codebook tables with their ids otherwise (the same values)."""
        if self.training:
            return [(dense, None)]
        return [(self.codebook(n).embedding, i) for n, i in zip(names, idx, strict=True)]

    def _tokens(self, b: FrameBatch, decode: bool = True, search: int = 1) -> TokenPass:
        """Encode and quantise (:func:`~policies.tokenizer.encoding.token_pass`; ``decode``:
        also the coarse hand, ``search``: candidates per searched token)."""
        return token_pass(self, b, decode, search)

    def _run(
        self, b: FrameBatch, shape: torch.Tensor | None
    ) -> tuple[TokenizerOutput, dict[str, torch.Tensor]]:
        """Encode, quantise, decode: the reconstruction (with its tokens) and commitments."""
        t = self._tokens(b)
        assert t.coarse is not None, "decode=True decodes the coarse hand"
        return self._finish(t.zq, t.feat, t.coarse, t.ctx, shape, t.indices), t.commits

    @staticmethod
    def _shape(b: FrameBatch) -> torch.Tensor | None:
        return None if not bool(b.shape.any()) else b.shape

    # ------------------------------------------------------------------ API
    def forward(self, batch: FrameBatch) -> tuple[TokenizerOutput, TokenizerLoss]:
        """Encodes, quantises and decodes a batch, and computes the objective.

        Args:
            batch: N frames.

        Returns:
            The reconstruction and the :class:`TokenizerLoss`.
        """
        if not isinstance(batch, FrameBatch):
            raise TokenizerInputError("batch", f"must be a FrameBatch, got {type(batch).__name__}")
        b = batch.to(self.eye6.device)
        shape = self._shape(b)
        out, commits = self._run(b, shape)
        return out, tokenizer_objective(self, b, out, commits, shape)

    @torch.no_grad()
    def encode(self, batch: FrameBatch, search: int = 1) -> torch.Tensor:
        """(N, n_tokens) int64 tokens of a batch (no codebook updates).

        Args:
            batch: N frames.
            search: 1 quantises each latent to its nearest entry. Above 1 the encoder also
                decodes: <g> is chosen among its ``search`` nearest entries as the one whose
                decoded keypoints are nearest the frame's (the other tokens as quantised), then
                the first refinement token likewise given that <g>. Costs about ``2 * search``
                keypoint decodes per frame (``Tokenizer.encode`` searches 8 by default).

        Raises:
            TokenizerInputError: ``search`` is not an integer in [1, codebook_size].
        """
        k = self.config.codebook_size
        if isinstance(search, bool) or not isinstance(search, int) or not 1 <= search <= k:
            raise TokenizerInputError("search", f"must be an integer in [1, {k}], got {search!r}")
        was = self.training
        self.eval()
        try:
            b = batch.to(self.eye6.device)
            return self._tokens(b, decode=False, search=search).indices
        finally:
            self.train(was)

    @torch.no_grad()
    def decode(
        self,
        tokens: torch.Tensor,
        object_index: torch.Tensor,
        objects: ObjectBank,
        shape: torch.Tensor | None = None,
        joint: torch.Tensor | None = None,
    ) -> TokenizerOutput:
        """Reconstructs N frames from their tokens (arguments, shapes and errors:
        :func:`policies.tokenizer.decoding.decode_tokens`)."""
        return decode_tokens(self, tokens, object_index, objects, shape, joint)

    def decode_latents(
        self,
        latents: dict[str, torch.Tensor],
        object_index: torch.Tensor,
        objects: ObjectBank,
        joint: torch.Tensor,
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
        """Differentiable decoding of dense quantised latents
        (:func:`policies.tokenizer.decoding.decode_latents`)."""
        return decode_latents(self, latents, object_index, objects, joint)


def build_model(config: TokenizerConfig) -> TokenizerModel:
    """The network of a configuration's variant: a :class:`TokenizerModel`, or a
    :class:`~policies.tokenizer.single_codebook.SingleCodebookModel` for ``"single"``."""
    if config.single:
        from policies.tokenizer.single_codebook import SingleCodebookModel

        return SingleCodebookModel(config)
    return TokenizerModel(config)
