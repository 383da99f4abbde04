"""The hierarchical VQ-VAE <g, l, r, j>: encoders, codebooks and coarse-to-fine decoders.

Encoding (per frame, conditioned on the object's feature ``o`` from its canonical point cloud):

    z_g = E_g(R, T, o),  z_l = E_l(P, o),  z_r = E_r(R, P, T, o),  z_j = E_j(J)

each quantised by its codebook (z_r by ``num_refine`` residual stages). Decoding follows the
paper's factorisation:

    (R, T) = D_g(g, j, o);  P = D_l(g, l, j, o);  (dR, dP, dT) = D_r(g, l, r, j, o);  J = D_j(j)
    final = (dR . R, P + dP, T + dT)

Rotations are decoded in the 6D form (the hand's P is 15 x 6 = 90 numbers, as in the paper);
``dR`` starts at the identity and ``dP``, ``dT`` at zero (the refinement head is zero-initialised).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import nn

from haoi_envs.geometry.rotations import (
    axis_angle_to_matrix,
    matrix_to_axis_angle,
    matrix_to_rot6d,
    rot6d_to_matrix,
)
from haoi_envs.hand import ManoLikeHand
from policies.tokenizer.config import TokenizerConfig
from policies.tokenizer.errors import TokenizerInputError
from policies.tokenizer.frames import FrameBatch, ObjectBank
from policies.tokenizer.losses import (
    joint_loss,
    mesh_loss,
    object_signed_distances,
    penetration_loss,
)
from policies.tokenizer.mlp import mlp
from policies.tokenizer.point_encoder import PointEncoder
from policies.tokenizer.quantizer import VectorQuantizer

TRANS_SCALE_M = 0.1
"""Translations enter and leave the networks divided by this (m), so they are near unit scale."""
ROT6D = 6
POSE6D = 90
NUM_POSE_AA = 45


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


def _aa_to_6d(aa: torch.Tensor) -> torch.Tensor:
    return matrix_to_rot6d(axis_angle_to_matrix(aa))


class TokenizerModel(nn.Module):
    """The tokenizer network.

    Args:
        config: the :class:`TokenizerConfig`.
    """

    def __init__(self, config: TokenizerConfig):
        super().__init__()
        c = self.config = config
        d, h, L, F = c.codebook_dim, c.hidden_dim, c.num_layers, c.point_feature_dim
        self.hand = ManoLikeHand()
        self.point_encoder = PointEncoder(F)
        ln = c.latent_norm
        self.enc_g = mlp(ROT6D + 3 + F, h, d, L, out_norm=ln)
        self.enc_l = mlp(POSE6D + F, h, d, L, out_norm=ln)
        j_dim = d if c.has_joint else 0
        self.dec_g = mlp(d + j_dim + F, h, ROT6D + 3, L)
        self.dec_l = mlp(2 * d + j_dim + F, h, POSE6D, L)
        if c.num_refine:
            self.enc_r = mlp(ROT6D + POSE6D + 3 + F, h, d, L, out_norm=ln)
            self.dec_r = mlp(3 * d + j_dim + F, h, ROT6D + POSE6D + 3, L, zero_last=True)
        if c.has_joint:
            self.enc_j = mlp(3, h, d, 1, out_norm=ln)
            self.dec_j = mlp(d, h, 3, 1)

        def vq() -> VectorQuantizer:
            return VectorQuantizer(c.codebook_size, d, c.beta, c.ema, c.ema_decay,
                                   c.dead_code_threshold, c.dead_code_every)  # fmt: skip

        self.codebooks = nn.ModuleDict({name: vq() for name in c.codebook_names})
        eye6 = matrix_to_rot6d(torch.eye(3))
        self.register_buffer("eye6", eye6, persistent=False)
        self.register_buffer("eye_pose6", eye6.repeat(15), persistent=False)

    # ------------------------------------------------------------------ pieces
    def codebook(self, token: str) -> VectorQuantizer:
        """The codebook of one token name (``"g"``, ``"l"``, ``"r1"`` ..., ``"j"``)."""
        return self.codebooks["shared" if self.config.shared_codebook else token]

    def object_features(self, object_index: torch.Tensor, objects: ObjectBank) -> torch.Tensor:
        """(N, F) feature of each frame's object (the point encoder runs once per object)."""
        uniq, inverse = torch.unique(object_index, return_inverse=True)
        pts = objects.clouds(uniq.tolist()).to(self.eye6.device)
        return self.point_encoder(pts)[inverse]

    def _latents(self, b: FrameBatch, feat: torch.Tensor) -> dict[str, torch.Tensor]:
        rot6, pose6, tr = _aa_to_6d(b.rot), _aa_to_6d(b.pose.view(-1, 15, 3)), b.trans
        pose6 = pose6.reshape(-1, POSE6D)
        tr = tr / TRANS_SCALE_M
        z = {
            "g": self.enc_g(torch.cat([rot6, tr, feat], -1)),
            "l": self.enc_l(torch.cat([pose6, feat], -1)),
        }
        if self.config.num_refine:
            z["r"] = self.enc_r(torch.cat([rot6, pose6, tr, feat], -1))
        if self.config.has_joint:
            z["j"] = self.enc_j(b.joint_vec)
        return z

    def _quantize(
        self, z: dict[str, torch.Tensor]
    ) -> tuple[dict[str, torch.Tensor], torch.Tensor, dict[str, torch.Tensor]]:
        """Quantised latents (``"r"`` summed over stages), (N, n_tokens) indices, losses."""
        zq: dict[str, torch.Tensor] = {}
        idx: dict[str, torch.Tensor] = {}
        losses: dict[str, torch.Tensor] = {}

        def add_loss(name: str, value: torch.Tensor) -> None:
            book = "shared" if self.config.shared_codebook else name
            losses[book] = losses.get(book, 0.0) + value

        for name in ("g", "l"):
            q = self.codebook(name)(z[name])
            zq[name], idx[name] = q.quantized, q.indices
            add_loss(name, q.loss)
        if self.config.num_refine:
            res, total = z["r"], 0.0
            for k in range(self.config.num_refine):
                name = f"r{k + 1}"
                q = self.codebook(name)(res)
                idx[name] = q.indices
                add_loss(name, q.loss)
                total = total + q.quantized
                res = res - q.quantized.detach()
            zq["r"] = total
        if self.config.has_joint:
            q = self.codebook("j")(z["j"])
            zq["j"], idx["j"] = q.quantized, q.indices
            add_loss("j", q.loss)
        indices = torch.stack([idx[n] for n in self.config.token_names], -1)
        return zq, indices, losses

    def _hand(self, rot, pose, trans, shape):
        return self.hand(rot, pose, trans, shape)

    def _decode(
        self, zq: dict[str, torch.Tensor], feat: torch.Tensor, shape: torch.Tensor | None
    ) -> tuple[dict[str, torch.Tensor], TokenizerOutput]:
        c = self.config
        jz = [zq["j"]] if c.has_joint else []
        g = self.dec_g(torch.cat([zq["g"], *jz, feat], -1))
        c_rot6, c_trans = g[:, :ROT6D] + self.eye6, g[:, ROT6D:] * TRANS_SCALE_M
        p_loc = self.dec_l(torch.cat([zq["g"], zq["l"], *jz, feat], -1)) + self.eye_pose6
        if c.num_refine:
            r = self.dec_r(torch.cat([zq["g"], zq["l"], zq["r"], *jz, feat], -1))
            d_rot = rot6d_to_matrix(r[:, :ROT6D] + self.eye6)
            rot6 = matrix_to_rot6d(d_rot @ rot6d_to_matrix(c_rot6))
            pose6 = p_loc + r[:, ROT6D : ROT6D + POSE6D]
            trans = c_trans + r[:, ROT6D + POSE6D :] * TRANS_SCALE_M
        else:
            rot6, pose6, trans = c_rot6, p_loc, c_trans
        jv = self.dec_j(zq["j"]) if c.has_joint else None
        final = self._hand(rot6, pose6, trans, shape)
        parts = {"c_rot6": c_rot6, "c_trans": c_trans, "p_loc": p_loc}
        out = TokenizerOutput(
            torch.empty(0), c_rot6, c_trans, p_loc, rot6, pose6, trans, jv,
            final.vertices, final.keypoints,
        )  # fmt: skip
        return parts, out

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
        c = self.config
        b = batch.to(self.eye6.device)
        feat = self.object_features(b.object_index, b.objects)
        zq, indices, commits = self._quantize(self._latents(b, feat))
        shape = self._shape(b)
        parts, out = self._decode(zq, feat, shape)
        out = _with_indices(out, indices)
        zero45 = torch.zeros(len(b), NUM_POSE_AA, device=b.rot.device)
        with torch.no_grad():
            gt_rigid = self.hand(b.rot, zero45, b.trans, shape).vertices
            gt_full = self.hand(b.rot, b.pose, b.trans, shape).vertices
        u = c.length_unit_m
        terms: dict[str, torch.Tensor] = {}
        terms["global"] = mesh_loss(
            self._hand(parts["c_rot6"], zero45, parts["c_trans"], shape).vertices, gt_rigid, u
        )
        lv = self._hand(parts["c_rot6"], parts["p_loc"], parts["c_trans"], shape).vertices
        terms["local"] = mesh_loss(lv, gt_full, u)
        if c.num_refine:
            terms["refine"] = mesh_loss(out.vertices, gt_full, u)
        sd = object_signed_distances(out.vertices, b.q, b.object_index, b.objects)
        terms["penetration"] = penetration_loss(sd, u)
        if c.has_joint:
            terms["joint"] = joint_loss(out.joint_vec, b.joint_vec)
        for book, value in commits.items():
            terms[f"commit_{book}"] = value
        terms["commit"] = sum(commits.values())
        weights = {"global": c.weight_global, "local": c.weight_local, "refine": c.weight_refine,
                   "penetration": c.weight_penetration, "joint": c.weight_joint,
                   "commit": c.weight_commit}  # fmt: skip
        total = sum(weights[k] * v for k, v in terms.items() if k in weights)
        return out, TokenizerLoss(total, terms)

    @torch.no_grad()
    def encode(self, batch: FrameBatch) -> torch.Tensor:
        """(N, n_tokens) int64 tokens of a batch (no codebook updates)."""
        was = self.training
        self.eval()
        try:
            b = batch.to(self.eye6.device)
            feat = self.object_features(b.object_index, b.objects)
            z = self._latents(b, feat)
            return self._quantize(z)[1]
        finally:
            self.train(was)

    @torch.no_grad()
    def decode(
        self,
        tokens: torch.Tensor,
        object_index: torch.Tensor,
        objects: ObjectBank,
        shape: torch.Tensor | None = None,
    ) -> TokenizerOutput:
        """Reconstructs N frames from their tokens.

        Args:
            tokens: (N, n_tokens) integer tokens.
            object_index: (N,) index into ``objects``.
            objects: the object bank.
            shape: (N, 10) or (10,) hand shape, or ``None`` (mean shape).

        Raises:
            TokenizerInputError: wrong token shape, dtype or range.
        """
        c = self.config
        n_tok = len(c.token_names)
        if not isinstance(tokens, torch.Tensor) or tokens.ndim != 2 or tokens.shape[1] != n_tok:
            got = tuple(tokens.shape) if isinstance(tokens, torch.Tensor) else type(tokens)
            raise TokenizerInputError(
                "tokens", f"expected (N, {n_tok}) for variant {c.variant!r} "
                f"{list(c.token_names)}, got {got}"
            )  # fmt: skip
        dev = self.eye6.device
        tokens = tokens.to(dev)
        cols = dict(zip(c.token_names, tokens.unbind(-1), strict=True))
        zq = {n: self.codebook(n).lookup(cols[n]) for n in ("g", "l")}
        if c.num_refine:
            zq["r"] = sum(self.codebook(f"r{k + 1}").lookup(cols[f"r{k + 1}"])
                          for k in range(c.num_refine))  # fmt: skip
        if c.has_joint:
            zq["j"] = self.codebook("j").lookup(cols["j"])
        feat = self.object_features(object_index.to(dev), objects)
        if shape is not None and not bool(shape.any()):
            shape = None
        _, out = self._decode(zq, feat, None if shape is None else shape.to(dev))
        return _with_indices(out, tokens.long())


def _with_indices(out: TokenizerOutput, indices: torch.Tensor) -> TokenizerOutput:
    from dataclasses import replace

    return replace(out, indices=indices)
