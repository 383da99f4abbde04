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

Rotations are decoded in the 6D form (the hand's P is 15 x 6 = 90 numbers, as in the paper);
``dR`` starts at the identity and ``dP``, ``dT`` at zero (the refinement head is zero-initialised).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, fields
from typing import NamedTuple, TypedDict, cast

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
SEARCH_CHUNK = 16384
"""Candidate rows decoded at once by the encoder's search (bounds its memory)."""
ROT6D = 6
POSE6D = 90
NUM_POSE_AA = 45
NUM_KEYPOINT_VALUES = 63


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


class _Encoded(TypedDict):
    """What :meth:`TokenizerModel._encode_hand` returns (see there)."""

    g: torch.Tensor
    l: torch.Tensor  # noqa: E741 (the paper's token name)
    hand: torch.Tensor
    kp: torch.Tensor | None


def _placed(local: torch.Tensor, rot6: torch.Tensor, tr: torch.Tensor) -> torch.Tensor:
    """Hands' keypoints ``local`` (N, 21, 3), m, in their own frames, rotated about the wrist
    (keypoint 0) by the 6D rotations (N, 6) and moved by ``tr`` (N, 3, units of TRANS_SCALE_M):
    (N, 63) in units of TRANS_SCALE_M. The hand model's global rotation and translation, without
    another pass through its kinematic chain."""
    root = local[:, :1]
    kp = (local - root) @ rot6d_to_matrix(rot6).transpose(-1, -2) + root
    return (kp / TRANS_SCALE_M + tr[:, None]).reshape(len(tr), -1)


def _aa_to_6d(aa: torch.Tensor) -> torch.Tensor:
    return matrix_to_rot6d(axis_angle_to_matrix(aa))


class JointMotion(NamedTuple):
    """The rigid motion of the moved part from rest (q = 0): ``x = rot @ x_rest + trans``.

    Attributes:
        rot: (N, 3, 3) rotation.
        trans: (N, 3) translation, m.
    """

    rot: torch.Tensor
    trans: torch.Tensor

    def to_rest(self, rot6: torch.Tensor, trans: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """A hand (6D rotation (N, 6), wrist (N, 3)) from the object frame into the rest frame."""
        rt = self.rot.transpose(-1, -2)
        r = matrix_to_rot6d(rt @ rot6d_to_matrix(rot6))
        return r, (rt @ (trans - self.trans)[..., None])[..., 0]

    def from_rest(self, rot6: torch.Tensor, trans: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """A hand from the rest frame back into the object frame (inverse of :meth:`to_rest`)."""
        r = matrix_to_rot6d(self.rot @ rot6d_to_matrix(rot6))
        return r, (self.rot @ trans[..., None])[..., 0] + self.trans


def joint_motion(
    joint_vec: torch.Tensor, axis: torch.Tensor, origin: torch.Tensor, revolute: torch.Tensor
) -> JointMotion:
    """The motion of the moved part given its J.

    The joint value is the projection of J on the joint's axis (J = axis * value), so a J that
    is off the axis (a decoded one) still gives a motion about the true axis.

    Args:
        joint_vec: (N, 3) J, rad (revolute) or m (prismatic).
        axis: (N, 3) unit joint axes at rest, object frame.
        origin: (N, 3) a point on each axis, m.
        revolute: (N,) bool joint types.
    """
    value = (joint_vec * axis).sum(-1, keepdim=True)  # (N, 1) rad or m
    rev = revolute[:, None]
    rot = axis_angle_to_matrix(axis * torch.where(rev, value, torch.zeros_like(value)))
    slide = axis * torch.where(rev, torch.zeros_like(value), value)
    trans = origin - (rot @ origin[..., None])[..., 0] + slide
    return JointMotion(rot, trans)


class TokenizerModel(nn.Module):
    """The tokenizer network.

    Args:
        config: the :class:`TokenizerConfig`.
    """

    eye6: torch.Tensor
    eye_pose6: torch.Tensor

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
        self._feature_key: tuple | None = None
        self._feature_bank: weakref.ref | None = None
        self._features: dict[int, torch.Tensor] = {}

    # ------------------------------------------------------------------ pieces
    @property
    def articulated(self) -> bool:
        """Whether the hand is tokenised in the moved part's rest frame (needs <j>)."""
        return self.config.has_joint and self.config.articulated_frame

    def codebook(self, token: str) -> VectorQuantizer:
        """The codebook of one token name (``"g"``, ``"l"``, ``"r1"`` ..., ``"j"``)."""
        book = self.codebooks["shared" if self.config.shared_codebook else token]
        return cast(VectorQuantizer, book)  # the ModuleDict holds only VectorQuantizers

    def _object_piece(self, object_index: torch.Tensor, objects: ObjectBank) -> Piece:
        """The object feature input: (M, F) features of the distinct objects, (N,) which.

        Outside training the features are cached per bank object, and recomputed whenever a
        point-encoder weight changes (an optimiser step or a loaded state bumps its version).
        """
        uniq, inverse = torch.unique(object_index, return_inverse=True)
        ids = uniq.tolist()
        if self.training or torch.is_grad_enabled():
            pts = objects.clouds(ids).to(self.eye6.device)
            return [(self.point_encoder(pts), inverse)]
        params = list(self.point_encoder.parameters())
        key = (str(self.eye6.device), tuple(p._version for p in params))
        bank = self._feature_bank() if self._feature_bank is not None else None
        if self._feature_key != key or bank is not objects:
            self._feature_key, self._features = key, {}
            self._feature_bank = weakref.ref(objects)
        missing = [i for i in ids if i not in self._features]
        if missing:
            feats = self.point_encoder(objects.clouds(missing).to(self.eye6.device))
            self._features.update(zip(missing, feats, strict=True))
        return [(torch.stack([self._features[i] for i in ids]), inverse)]

    def _joint_scale(self, revolute: torch.Tensor) -> torch.Tensor:
        """(N, 1) unit of each frame's J in the joint loss and the <j> branch's input."""
        c = self.config
        one = torch.ones(revolute.shape[0], 1, device=revolute.device)
        return torch.where(revolute[:, None], one * c.joint_unit_rad, one * c.joint_unit_m)

    def _joint_input(self, joint_vec: torch.Tensor, ctx: _Context) -> torch.Tensor:
        """E_j's input: (N, 1) J along the joint axis, or (N, 3) J (see ``joint_axis_frame``).

        Prismatic J is rescaled to the revolute range, so both joint types fill the branch alike.
        """
        x = joint_vec * (self.config.joint_unit_rad / self._joint_scale(ctx.revolute))
        if self.config.joint_axis_frame:
            return (x * ctx.axis).sum(-1, keepdim=True)
        return x

    def _decode_joint(self, zq_j: Piece, ctx: _Context) -> torch.Tensor:
        """D_j: (N, 3) J (rad or m) from the quantised <j> latent."""
        j = apply_mlp(self.dec_j, [zq_j]) / (self.config.joint_unit_rad
                                              / self._joint_scale(ctx.revolute))  # fmt: skip
        return ctx.axis * j if self.config.joint_axis_frame else j

    def _encode_hand(
        self, b: FrameBatch, feat: Piece, motion: JointMotion | None, anchor: torch.Tensor
    ) -> _Encoded:
        """Latents of g and l, and the hand in the tokenised frame (N, 99) (6D R, 6D P, T / s).

        Args:
            motion: the joint motion into whose rest frame the hand is taken (``None``: the
                object frame).
            anchor: (N, 3) origin of the tokenised translation in that frame, m.
        """
        rot6, pose6 = _aa_to_6d(b.rot), _aa_to_6d(b.pose.view(-1, 15, 3)).reshape(-1, POSE6D)
        trans = b.trans
        if motion is not None:
            rot6, trans = motion.to_rest(rot6, trans)
        tr = (trans - anchor) / TRANS_SCALE_M
        g_in, l_in = [rot6, tr], [pose6]
        kp = None
        if self.config.keypoint_input:
            n = len(tr)
            local = self._local_keypoints(pose6)
            rest = self._local_keypoints(self.eye_pose6[None]).expand(n, -1, -1)
            g_in.append(_placed(rest, rot6, tr))  # the rigid hand M(R, 0, T)
            l_in.append(local.reshape(n, NUM_KEYPOINT_VALUES) / TRANS_SCALE_M)
            kp = _placed(local, rot6, tr)  # M(R, P, T), for E_r
        return {
            "g": apply_mlp(self.enc_g, [[(torch.cat(g_in, -1), None)], feat]),
            "l": apply_mlp(self.enc_l, [[(torch.cat(l_in, -1), None)], feat]),
            "hand": torch.cat([rot6, pose6, tr], -1),
            "kp": kp,
        }

    def _local_keypoints(self, pose6: torch.Tensor) -> torch.Tensor:
        """(N, 21, 3) keypoints of the mean-shape hand of pose (N, 90) in its own frame, m."""
        n = len(pose6)
        eye = self.eye6.expand(n, -1)
        return self.hand.keypoints(eye, pose6, torch.zeros(n, 3, device=pose6.device))

    def _quantize(
        self, z: torch.Tensor, names: tuple[str, ...], losses: dict[str, torch.Tensor]
    ) -> tuple[torch.Tensor, list[torch.Tensor]]:
        """Quantises one latent with the codebooks ``names`` in turn (residual stages).

        Returns the summed quantised latent and each stage's (N,) indices; adds the commitment
        losses to ``losses`` (per codebook).
        """
        res, idx = z, []
        total: torch.Tensor | None = None
        for k, name in enumerate(names):
            q = self.codebook(name)(res)
            idx.append(q.indices)
            book = "shared" if self.config.shared_codebook else name
            losses[book] = losses.get(book, 0.0) + q.loss
            total = q.quantized if total is None else total + q.quantized
            if k + 1 < len(names):
                res = res - q.quantized.detach()
        assert total is not None, "quantised with no codebook"
        return total, idx

    def _coarse(self, zq: dict[str, Piece], feat: Piece) -> dict[str, torch.Tensor]:
        """D_g and D_l: coarse rotation (N, 6), translation (N, 3) / TRANS_SCALE_M, pose (N, 90)."""
        jz = [zq["j"]] if self.config.has_joint else []
        g = apply_mlp(self.dec_g, [zq["g"], *jz, feat])
        p_loc = apply_mlp(self.dec_l, [zq["g"], zq["l"], *jz, feat]) + self.eye_pose6
        return {"rot6": g[:, :ROT6D] + self.eye6, "tr": g[:, ROT6D:], "pose6": p_loc}

    def _refine_input(
        self, hand: torch.Tensor, kp: torch.Tensor | None, coarse: dict[str, torch.Tensor]
    ) -> torch.Tensor:
        """E_r's input: the hand (N, 99), then with ``residual_encoder`` the coarse hand (N, 99,
        detached), then with ``keypoint_input`` the hand's keypoints ``kp`` (N, 63; see
        :meth:`_encode_hand`)."""
        parts = [hand]
        if self.config.residual_encoder:
            parts.append(torch.cat([coarse["rot6"], coarse["pose6"], coarse["tr"]], -1).detach())
        if self.config.keypoint_input:
            assert kp is not None, "keypoint_input: _encode_hand gives the keypoints"
            parts.append(kp)
        return torch.cat(parts, -1)

    def _refine(
        self, zq: dict[str, Piece], feat: Piece, coarse: dict[str, torch.Tensor]
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """D_r composed with the coarse hand: final rotation (N, 6), pose (N, 90), tr (N, 3)."""
        if not self.config.num_refine:
            return coarse["rot6"], coarse["pose6"], coarse["tr"]
        jz = [zq["j"]] if self.config.has_joint else []
        r = apply_mlp(self.dec_r, [zq["g"], zq["l"], zq["r"], *jz, feat])
        d_rot = rot6d_to_matrix(r[:, :ROT6D] + self.eye6)
        rot6 = matrix_to_rot6d(d_rot @ rot6d_to_matrix(coarse["rot6"]))
        return rot6, coarse["pose6"] + r[:, ROT6D : ROT6D + POSE6D], coarse["tr"] + r[:, -3:]

    def _final_params(
        self,
        zq: dict[str, Piece],
        feat: Piece,
        coarse: dict[str, torch.Tensor],
        ctx: _Context,
        jv: torch.Tensor | None = None,
    ) -> tuple[
        torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor | None
    ]:
        """Refines and decodes J: the coarse rotation (N, 6) and translation (N, 3), the final
        rotation (N, 6), pose (N, 90) and translation (N, 3) in the object frame (m), and J
        (N, 3) or ``None``.

        Args:
            jv: (N, 3) J already decoded from ``zq["j"]`` (``None``: decode it here).
        """
        rot6, pose6, tr = self._refine(zq, feat, coarse)
        c_rot6, c_trans = coarse["rot6"], coarse["tr"] * TRANS_SCALE_M + ctx.anchor
        trans = tr * TRANS_SCALE_M + ctx.anchor
        if jv is None and self.config.has_joint:
            jv = self._decode_joint(zq["j"], ctx)
        if self.articulated:
            assert jv is not None, "articulated implies has_joint"
            motion = ctx.motion(jv.detach())  # the frame the encoder used (see _tokens)
            c_rot6, c_trans = motion.from_rest(c_rot6, c_trans)
            rot6, trans = motion.from_rest(rot6, trans)
        return c_rot6, c_trans, rot6, pose6, trans, jv

    def _finish(
        self,
        zq: dict[str, Piece],
        feat: Piece,
        coarse: dict[str, torch.Tensor],
        ctx: _Context,
        shape: torch.Tensor | None,
    ) -> TokenizerOutput:
        """Refines, decodes J, and returns the hand in the object frame."""
        c_rot6, c_trans, rot6, pose6, trans, jv = self._final_params(zq, feat, coarse, ctx)
        final = self.hand(rot6, pose6, trans, shape)
        return TokenizerOutput(
            torch.empty(0), c_rot6, c_trans, coarse["pose6"], rot6, pose6, trans, jv,
            final.vertices, final.keypoints,
        )  # fmt: skip

    def _pieces(self, cols: dict[str, torch.Tensor]) -> dict[str, Piece]:
        """The quantised latents of token columns (token name -> (N,) ids) as codebook tables
        with ids, grouped by branch (``g``, ``l``, ``r``, ``j``)."""
        c = self.config
        groups = {"g": ("g",), "l": ("l",), "r": c.token_names[2 : 2 + c.num_refine]}
        if c.has_joint:
            groups["j"] = ("j",)
        zq: dict[str, Piece] = {}
        for key, names in groups.items():
            if names:
                books = [self.codebook(n) for n in names]
                zq[key] = [(q.embedding, q.check_indices(cols[n]))
                           for n, q in zip(names, books, strict=True)]  # fmt: skip
        return zq

    def _search(
        self,
        cols: dict[str, torch.Tensor],
        token: str,
        z: torch.Tensor,
        k: int,
        feat: Piece,
        ctx: _Context,
        target: torch.Tensor,
        shape: torch.Tensor | None,
        enc: _Encoded | None = None,
    ) -> torch.Tensor:
        """Analysis by synthesis: of the ``k`` entries nearest the latent ``z`` (N, d) in the
        codebook of ``token``, the one whose decoded keypoints are nearest ``target``.

        The other tokens stay as in ``cols``, except that with ``residual_encoder`` each <g>
        candidate gets the refinement tokens E_r gives for its own coarse hand (from ``enc``,
        the tokenised hand and its keypoints of :meth:`_encode_hand`). Frames are tried in
        chunks of :data:`SEARCH_CHUNK` candidate rows.

        Returns:
            (N,) the chosen ids of ``token``.
        """
        cand = self.codebook(token).nearest_k(z, k)  # (N, k)
        zq_frames = self._pieces(cols)
        # D_j reads only <j>, D_g and D_l no refinement token: what they decode per frame is
        # shared by the frame's candidates.
        jv = self._decode_joint(zq_frames["j"], ctx) if self.config.has_joint else None
        fixed = None if token in ("g", "l") else self._coarse(zq_frames, feat)
        chosen = []
        step = max(1, SEARCH_CHUNK // k)
        for s in range(0, len(z), step):
            rows = torch.arange(s, min(len(z), s + step), device=z.device).repeat_interleave(k)
            trial = {n: c[rows] for n, c in cols.items()}
            trial[token] = cand[s : s + step].reshape(-1)
            zq = self._pieces(trial)
            f: Piece = [(x[rows], None) if i is None else (x, i[rows]) for x, i in feat]
            cx = ctx.take(rows)
            if fixed is None:
                coarse = self._coarse(zq, f)
                if token == "g" and self.config.residual_encoder and self.config.num_refine:
                    assert enc is not None, "the <g> search is given the encoded hand"
                    kp = None if enc["kp"] is None else enc["kp"][rows]
                    trial.update(self._refine_tokens(enc["hand"][rows], kp, coarse, f)[1])
                    zq = self._pieces(trial)
            else:
                coarse = {n: v[rows] for n, v in fixed.items()}
            jv_rows = None if jv is None else jv[rows]
            *_, rot6, pose6, trans, _ = self._final_params(zq, f, coarse, cx, jv_rows)
            kp = self.hand.keypoints(rot6, pose6, trans, None if shape is None else shape[rows])
            err = (kp - target[rows]).norm(dim=-1).mean(-1).view(-1, k)  # (n, k) m
            chosen.append(cand[s : s + step].gather(1, err.argmin(1, keepdim=True))[:, 0])
        return torch.cat(chosen)

    def _refine_tokens(
        self,
        hand: torch.Tensor,
        kp: torch.Tensor | None,
        coarse: dict[str, torch.Tensor],
        feat: Piece,
    ) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        """E_r's latent (N, d) of the hand (N, 99, keypoints ``kp``) given its coarse hand (what
        E_r reads with ``residual_encoder``), and its nearest refinement tokens (token name ->
        (N,) ids)."""
        names = self.config.token_names[2 : 2 + self.config.num_refine]
        z_r = apply_mlp(self.enc_r, [[(self._refine_input(hand, kp, coarse), None)], feat])
        _, ids = self._quantize(z_r, names, {})
        return z_r, dict(zip(names, ids, strict=True))

    def _quantized(self, names: tuple[str, ...], dense: torch.Tensor, idx: list) -> Piece:
        """The quantised latent as a :data:`Piece`: dense in training (straight-through
        gradients), the codebook tables with their ids otherwise (the same values)."""
        if self.training:
            return [(dense, None)]
        return [(self.codebook(n).embedding, i) for n, i in zip(names, idx, strict=True)]

    def _tokens(self, b: FrameBatch, decode: bool = True, search: int = 1) -> dict:
        """Encode and quantise: quantised latents, indices, coarse hand, context, commitments.

        Args:
            decode: also run D_g and D_l (the coarse hand); without it (encoding only) they run
                only if the refinement encoder needs them.
            search: candidates per searched token (see :meth:`encode`); above 1 only
                ``indices`` reflects the search (the other outputs are of the nearest entries).
        """
        feat = self._object_piece(b.object_index, b.objects)
        assert b.joint is not None, "FrameBatch.__post_init__ fills it"
        ctx = _Context.of(b.objects, b.object_index, b.joint, self.config.anchor_translation)
        commits: dict[str, torch.Tensor] = {}
        zq: dict[str, Piece] = {}
        idx: dict[str, torch.Tensor] = {}

        def quantize(name: str, z: torch.Tensor, names: tuple[str, ...]) -> None:
            dense, ids = self._quantize(z, names, commits)
            zq[name] = self._quantized(names, dense, ids)
            idx.update(zip(names, ids, strict=True))

        motion = None
        if self.config.has_joint:
            quantize("j", apply_mlp(self.enc_j, [[(self._joint_input(b.joint_vec, ctx),
                                                    None)]]), ("j",))  # fmt: skip
            if self.articulated:
                # The rest frame of the *decoded* J, which decoding reapplies exactly, so the
                # quantisation error of <j> does not move the hand.
                motion = ctx.motion(self._decode_joint(zq["j"], ctx).detach())
        enc = self._encode_hand(b, feat, motion, ctx.anchor)
        quantize("g", enc["g"], ("g",))
        quantize("l", enc["l"], ("l",))
        need = decode or (self.config.num_refine and self.config.residual_encoder)
        coarse = self._coarse(zq, feat) if need else {}
        if self.config.num_refine:
            names = self.config.token_names[2 : 2 + self.config.num_refine]
            r_in = self._refine_input(enc["hand"], enc["kp"], coarse)
            z_r = apply_mlp(self.enc_r, [[(r_in, None)], feat])
            quantize("r", z_r, names)
        if search > 1:
            shape = self._shape(b)
            target = self.hand.keypoints(b.rot, b.pose, b.trans, shape)
            idx["g"] = self._search(idx, "g", enc["g"], search, feat, ctx, target, shape, enc)
            if self.config.num_refine:
                r1 = self.config.token_names[2]
                if self.config.residual_encoder:  # E_r again, for the chosen <g>'s coarse hand
                    chosen = self._coarse(self._pieces(idx), feat)
                    z_r, ids = self._refine_tokens(enc["hand"], enc["kp"], chosen, feat)
                    idx.update(ids)
                idx[r1] = self._search(idx, r1, z_r, search, feat, ctx, target, shape)
        indices = torch.stack([idx[n] for n in self.config.token_names], -1)
        return {"zq": zq, "indices": indices, "coarse": coarse, "ctx": ctx, "feat": feat,
                "commits": commits}  # fmt: skip

    def _run(
        self, b: FrameBatch, shape: torch.Tensor | None
    ) -> tuple[TokenizerOutput, dict[str, torch.Tensor]]:
        """Encode, quantise, decode: the reconstruction (with its tokens) and commitments."""
        t = self._tokens(b)
        out = self._finish(t["zq"], t["feat"], t["coarse"], t["ctx"], shape)
        return _with_indices(out, t["indices"]), t["commits"]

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
        shape = self._shape(b)
        out, commits = self._run(b, shape)
        zero45 = torch.zeros(len(b), NUM_POSE_AA, device=b.rot.device)
        with torch.no_grad():
            gt_rigid = self.hand(b.rot, zero45, b.trans, shape).vertices
            gt_full = self.hand(b.rot, b.pose, b.trans, shape).vertices
        u = c.length_unit_m
        terms: dict[str, torch.Tensor] = {}
        terms["global"] = mesh_loss(
            self.hand(out.coarse_rot6d, zero45, out.coarse_trans, shape).vertices, gt_rigid, u
        )
        lv = self.hand(out.coarse_rot6d, out.local_pose6d, out.coarse_trans, shape).vertices
        terms["local"] = mesh_loss(lv, gt_full, u)
        if c.num_refine:
            terms["refine"] = mesh_loss(out.vertices, gt_full, u)
        sd = object_signed_distances(out.vertices, b.q, b.object_index, b.objects)
        terms["penetration"] = penetration_loss(sd, u)
        if c.has_joint:
            assert b.joint is not None and out.joint_vec is not None, "has_joint decodes J"
            _, _, revolute = b.objects.joint_frames(b.object_index, b.joint)
            terms["joint"] = joint_loss(out.joint_vec, b.joint_vec, self._joint_scale(revolute))
        for book, value in commits.items():
            terms[f"commit_{book}"] = value
        # Never empty (<g> and <l> always commit), so a tensor, not sum()'s start 0.
        terms["commit"] = cast(torch.Tensor, sum(commits.values()))
        weights = {"global": c.weight_global, "local": c.weight_local, "refine": c.weight_refine,
                   "penetration": c.weight_penetration, "joint": c.weight_joint,
                   "commit": c.weight_commit}  # fmt: skip
        total = cast(torch.Tensor, sum(weights[k] * v for k, v in terms.items() if k in weights))
        return out, TokenizerLoss(total, terms)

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
            return self._tokens(b, decode=False, search=search)["indices"]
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
        object_index = object_index.to(dev)
        if joint is None:
            joint = torch.zeros_like(object_index)
        else:
            joint = joint.to(dev)
            if tuple(joint.shape) != tuple(object_index.shape) or joint.dtype.is_floating_point:
                raise TokenizerInputError("joint", f"expected ({len(object_index)},) integers")
            objects.check_joints(object_index, joint)
        zq = self._pieces(dict(zip(c.token_names, tokens.unbind(-1), strict=True)))
        feat = self._object_piece(object_index, objects)
        if shape is not None and not bool(shape.any()):
            shape = None
        ctx = _Context.of(objects, object_index, joint, c.anchor_translation)
        coarse = self._coarse(zq, feat)
        out = self._finish(zq, feat, coarse, ctx, None if shape is None else shape.to(dev))
        return _with_indices(out, tokens.long())

    def decode_latents(
        self,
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
        c = self.config
        missing = [n for n in c.token_names if n not in latents]
        if missing:
            raise TokenizerInputError("latents", f"missing {missing} of {list(c.token_names)}")
        groups = {"g": ("g",), "l": ("l",), "r": c.token_names[2 : 2 + c.num_refine]}
        if c.has_joint:
            groups["j"] = ("j",)
        zq: dict[str, Piece] = {
            key: [(latents[n], None) for n in names] for key, names in groups.items() if names
        }
        dev = self.eye6.device
        with torch.no_grad():  # cached per object outside training
            feat = self._object_piece(object_index.to(dev), objects)
        ctx = _Context.of(objects, object_index.to(dev), joint.to(dev), c.anchor_translation)
        coarse = self._coarse(zq, feat)
        _, _, rot6, _, trans, jv = self._final_params(zq, feat, coarse, ctx)
        return rot6, trans, jv


@dataclass(frozen=True)
class _Context:
    """Per-frame moved joint (rest frame) of a batch."""

    axis: torch.Tensor
    origin: torch.Tensor
    revolute: torch.Tensor
    anchor: torch.Tensor  # (N, 3) origin of the tokenised translation (zero: object origin)

    @classmethod
    def of(
        cls, objects: ObjectBank, object_index: torch.Tensor, joint: torch.Tensor, anchored: bool
    ) -> _Context:
        frames = objects.joint_frames(object_index, joint)
        anchor = objects.anchors(object_index, joint) if anchored else torch.zeros_like(frames[1])
        return cls(*frames, anchor)

    def motion(self, joint_vec: torch.Tensor) -> JointMotion:
        return joint_motion(joint_vec, self.axis, self.origin, self.revolute)

    def take(self, rows: torch.Tensor) -> _Context:
        """The context of the frames ``rows`` (M,) of this batch."""
        return _Context(*(getattr(self, f.name)[rows] for f in fields(self)))


def _with_indices(out: TokenizerOutput, indices: torch.Tensor) -> TokenizerOutput:
    from dataclasses import replace

    return replace(out, indices=indices)
