"""The MANO-like hand as a differentiable, batched torch module.

Parameters follow MANO: global rotation ``rot`` (axis-angle (..., 3) or 6D (..., 6)) about the
wrist joint, pose ``pose`` of joints 1..15 in MANO's order (axis-angle (..., 45) or 6D (..., 90),
each rotation in its joint's rest-aligned frame, i.e. the hand frame at rest), translation
``trans`` (..., 3) = the wrist position, and ``shape`` (10,) or (..., 10) (see
:mod:`haoi_envs.hand.anatomy`). World transforms of the joint frames are

    G_0 = [R(rot) | trans],    G_k = G_parent(k) @ [R(pose_k) | J_k - J_parent(k)],

so ``x_world = R(rot) @ x_hand + trans`` at rest and ``keypoints[..., 0, :] == trans`` exactly.
Fingertips are fixed points of the distal segments. The 778 mesh vertices are skinned by linear
blend skinning with at most two bones per vertex; all shape dependence is folded into a few
per-part 3x5 matrices, so the mesh costs one small batched matrix product per part group.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from haoi_envs.constants import MANO16_TO_21, NUM_HAND_VERTICES
from haoi_envs.geometry.rotations import axis_angle_to_matrix, rot6d_to_matrix
from haoi_envs.hand import anatomy, mesh_template
from haoi_envs.hand.validation import check_hand_args


@dataclass(frozen=True)
class HandOutput:
    """What the hand model computes (world frame, metres).

    Attributes:
        vertices: (..., 778, 3) mesh vertices.
        keypoints: (..., 21, 3) keypoints in MANO-21 order.
        joints: (..., 16, 3) joint centres in MANO order.
        transforms: (..., 16, 4, 4) world transforms of the joint frames (rotation aligned with
            the hand frame at rest, origin at the joint centre).
    """

    vertices: torch.Tensor
    keypoints: torch.Tensor
    joints: torch.Tensor
    transforms: torch.Tensor


def _keypoint_index() -> list[int]:
    """Index into ``[16 joints, 5 tips in MANO digit order]`` of each MANO-21 keypoint."""
    # constants.MANO16_TO_21 indexes [16 joints, tips (thumb, index, middle, ring, little)].
    tip_pos = {16 + i: 16 + anatomy.TIP_ORDER[i] for i in range(5)}
    return [tip_pos.get(i, i) for i in MANO16_TO_21]


class ManoLikeHand(nn.Module):
    """The open MANO-like hand (16 joints, 21 keypoints, 778 vertices, 10 shape parameters).

    Args:
        dtype: floating dtype of the computation and outputs.
        device: device of the buffers (inputs are moved there).
    """

    # Buffers (registered in __init__), declared so type checkers see tensors.
    seg_frames: torch.Tensor
    k_seg: torch.Tensor
    k_palm: torch.Tensor
    seg_template: torch.Tensor
    seg_weights: torch.Tensor
    palm_template: torch.Tensor
    palm_weights: torch.Tensor
    seg_slot_bones: torch.Tensor
    palm_slot_bones: torch.Tensor
    seg_slot_parts: torch.Tensor
    kp_index: torch.Tensor
    faces: torch.Tensor
    part_of_vertex: torch.Tensor
    zero_shape: torch.Tensor

    def __init__(
        self, dtype: torch.dtype = torch.float32, device: torch.device | str | None = None
    ):
        super().__init__()
        mt = mesh_template

        def buf(name: str, value: np.ndarray, integer: bool = False) -> None:
            t = torch.as_tensor(np.array(value), device=device)
            self.register_buffer(name, t.long() if integer else t.to(dtype), persistent=False)

        buf("seg_frames", anatomy.JOINT_FRAMES[1:])  # (15, 3, 3)
        ones = np.ones((*mt.SEGMENT_TEMPLATE.shape[:2], 1))
        seg_h = np.concatenate([mt.SEGMENT_TEMPLATE, ones], -1)  # (15, 42, 5)
        buf("k_seg", (mt.SEGMENT_WEIGHTS[..., :, None] * seg_h[..., None, :]).reshape(15, -1, 15))
        palm_h = np.concatenate([mt.PALM_TEMPLATE, np.ones((len(mt.PALM_TEMPLATE), 1))], -1)
        buf("k_palm", (mt.PALM_WEIGHTS[:, :, None] * palm_h[:, None, :]).reshape(-1, 20))
        buf("seg_template", mt.SEGMENT_TEMPLATE)  # (15, 42, 4)
        buf("seg_weights", mt.SEGMENT_WEIGHTS)  # (15, 42, 3)
        buf("palm_template", mt.PALM_TEMPLATE)  # (148, 3)
        buf("palm_weights", mt.PALM_WEIGHTS)  # (148, 5)
        buf("seg_slot_bones", mt.SEGMENT_SLOT_BONES.reshape(-1), integer=True)  # (45,)
        buf("palm_slot_bones", np.array(mt.PALM_SLOT_BONES), integer=True)  # (5,)
        buf("seg_slot_parts", np.repeat(np.arange(1, 16), 3), integer=True)  # (45,)
        buf("kp_index", np.array(_keypoint_index()), integer=True)  # (21,)
        buf("faces", mt.FACES, integer=True)
        buf("part_of_vertex", mt.PART_OF_VERTEX, integer=True)
        buf("zero_shape", np.zeros((1, anatomy.NUM_SHAPE)))

    @property
    def dtype(self) -> torch.dtype:
        """Floating dtype of the model."""
        return self.seg_frames.dtype

    @property
    def device(self) -> torch.device:
        """Device of the model's buffers."""
        return self.seg_frames.device

    @property
    def part_faces(self) -> tuple[torch.Tensor, ...]:
        """16 (F_p, 3) face tensors, one closed surface per part (global vertex indices)."""
        part_of_face = self.part_of_vertex[self.faces[:, 0]]
        return tuple(self.faces[part_of_face == p] for p in range(mesh_template.NUM_PARTS))

    # ----------------------------------------------------------------------------------------
    def _skeleton(self, shape: torch.Tensor | None) -> anatomy.Skeleton:
        return anatomy.rest_skeleton(self.zero_shape if shape is None else shape)

    @staticmethod
    def _rotations(rot: torch.Tensor, pose: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(N, 3, 3) global and (N, 15, 3, 3) local joint rotations."""
        n = pose.shape[0]
        if pose.shape[-1] == 45 and rot.shape[-1] == 3:
            r = axis_angle_to_matrix(torch.cat([rot[:, None], pose.view(n, 15, 3)], 1))
            return r[:, 0], r[:, 1:]
        rg = axis_angle_to_matrix(rot) if rot.shape[-1] == 3 else rot6d_to_matrix(rot)
        if pose.shape[-1] == 45:
            return rg, axis_angle_to_matrix(pose.view(n, 15, 3))
        return rg, rot6d_to_matrix(pose.view(n, 15, 6))

    def _chain(
        self, rg: torch.Tensor, rp: torch.Tensor, trans: torch.Tensor, sk: anatomy.Skeleton
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """World joint rotations (N, 16, 3, 3), positions (N, 16, 3) and tips (N, 5, 3)."""
        n = rg.shape[0]
        rp = rp.view(n, 5, 3, 3, 3)  # digit, level
        jd = sk.joints[:, 1:].view(-1, 5, 3, 3)  # (S, 5, level, 3)
        offs = torch.cat([jd, sk.tips[:, :, None]], 2)
        offs = torch.cat([offs[:, :, :1], offs[:, :, 1:] - offs[:, :, :-1]], 2)  # (S, 5, 4, 3)
        r = rg[:, None].expand(n, 5, 3, 3)
        t = trans[:, None].expand(n, 5, 3)
        rs, ts = [], []
        for level in range(4):
            t = t + (r @ offs[:, :, level, :, None]).squeeze(-1)
            if level == 3:
                break
            r = r @ rp[:, :, level]
            rs.append(r)
            ts.append(t)
        rw = torch.cat([rg[:, None], torch.stack(rs, 2).view(n, 15, 3, 3)], 1)
        tw = torch.cat([trans[:, None], torch.stack(ts, 2).view(n, 15, 3)], 1)
        return rw, tw, t

    def _keypoints(self, tw: torch.Tensor, tips: torch.Tensor) -> torch.Tensor:
        return torch.cat([tw, tips], 1)[:, self.kp_index]

    def _segment_local(self, sk: anatomy.Skeleton) -> torch.Tensor:
        """(S, 15, 42, 3) rest segment vertices relative to their own joint, hand frame."""
        t = self.seg_template  # (15, 42, 4)
        x = sk.lengths[..., None] * t[:, :, 0] + sk.half_breadth[..., None] * t[:, :, 1]
        y = sk.half_breadth[..., None] * t[:, :, 2]
        z = sk.half_thickness[..., None] * t[:, :, 3]
        local = torch.stack([x, y, z], -1)  # (S, 15, 42, 3) in the digit frame
        return local @ self.seg_frames.transpose(-1, -2)[None]

    def _skin_shared(
        self, rw: torch.Tensor, tw: torch.Tensor, sk: anatomy.Skeleton
    ) -> torch.Tensor:
        """(N, 778, 3) skinned vertices when every hand has the same shape (``sk`` of size 1).

        The rest offsets ``v - J_b`` are then the same for the whole batch and go into the skin
        matrices ``K``; the per-hand factors are just the bone transforms ``[R_b | t_b]``.
        """
        n = rw.shape[0]
        j = sk.joints[0]
        seg = self._segment_local(sk)[0] + j[1:, None]  # (15, 42, 3) rest vertices
        u = seg[:, :, None] - j[self.seg_slot_bones].view(15, 1, 3, 3)  # (15, 42, slot, 3)
        u = torch.cat([u, torch.ones_like(u[..., :1])], -1) * self.seg_weights[..., None]
        k_seg = u.view(15, -1, 12)
        palm = self.palm_template * sk.palm_scale  # (148, 3)
        u = palm[:, None] - j[self.palm_slot_bones][None]  # (148, 5, 3)
        u = torch.cat([u, torch.ones_like(u[..., :1])], -1) * self.palm_weights[..., None]
        k_palm = u.view(-1, 20)
        g = torch.cat([rw, tw[..., None]], -1).permute(1, 3, 0, 2)  # (16, 4, N, 3)
        q_seg = g.index_select(0, self.seg_slot_bones).reshape(15, 12, n * 3)
        q_palm = g.index_select(0, self.palm_slot_bones).reshape(20, n * 3)
        out = torch.cat([k_palm @ q_palm, torch.bmm(k_seg, q_seg).view(-1, n * 3)], 0)
        return out.view(-1, n, 3).transpose(0, 1).contiguous()

    def _skin_batched(
        self, rw: torch.Tensor, tw: torch.Tensor, sk: anatomy.Skeleton
    ) -> torch.Tensor:
        """(N, 778, 3) skinned vertices for per-hand shapes (``sk`` of size N).

        Shape dependence goes into per-part, per-slot 3x5 (segments) and 3x4 (palm) matrices
        ``Q = [R_b F_p S_p | R_b (J_p - J_b) + t_b]`` that multiply the shape-free template.
        """
        n = rw.shape[0]
        f = self.seg_frames  # (15, 3, 3)
        length, ry = sk.lengths[..., None], sk.half_breadth[..., None]
        m = torch.stack(
            [
                f[:, :, 0] * length,
                f[:, :, 0] * ry,
                f[:, :, 1] * ry,
                f[:, :, 2] * sk.half_thickness[..., None],
            ],
            -1,
        )  # (N, 15, 3, 4)
        rb = rw[:, self.seg_slot_bones].view(n, 15, 3, 3, 3)
        jd = sk.joints[:, self.seg_slot_parts] - sk.joints[:, self.seg_slot_bones]  # (N, 45, 3)
        off = (rb @ jd.view(n, 15, 3, 3, 1)).squeeze(-1) + tw[:, self.seg_slot_bones].view(
            n, 15, 3, 3
        )
        q = torch.cat([rb @ m[:, :, None], off[..., None]], -1)  # (N, 15, slot, 3, 5)
        q = q.permute(1, 2, 4, 0, 3).reshape(15, 15, n * 3)
        seg = torch.bmm(self.k_seg, q).view(-1, n * 3)
        rb = rw[:, self.palm_slot_bones]  # (N, 5, 3, 3)
        jb = sk.joints[:, self.palm_slot_bones]  # (N, 5, 3)
        off = tw[:, self.palm_slot_bones] - (rb @ jb[..., None]).squeeze(-1)
        q = torch.cat([rb * sk.palm_scale[:, None, None, :], off[..., None]], -1)  # (N, 5, 3, 4)
        palm = self.k_palm @ q.permute(1, 3, 0, 2).reshape(20, n * 3)
        return torch.cat([palm, seg], 0).view(-1, n, 3).transpose(0, 1).contiguous()

    def _skin(self, rw: torch.Tensor, tw: torch.Tensor, sk: anatomy.Skeleton) -> torch.Tensor:
        if sk.joints.shape[0] == 1:
            return self._skin_shared(rw, tw, sk)
        return self._skin_batched(rw, tw, sk)

    @staticmethod
    def _transforms(rw: torch.Tensor, tw: torch.Tensor) -> torch.Tensor:
        top = torch.cat([rw, tw[..., None]], -1)  # (N, 16, 3, 4)
        bottom = torch.zeros_like(top[..., :1, :])
        bottom[..., 0, 3] = 1.0
        return torch.cat([top, bottom], -2)

    # ----------------------------------------------------------------------------------------
    def forward(
        self,
        rot: torch.Tensor,
        pose: torch.Tensor,
        trans: torch.Tensor,
        shape: torch.Tensor | None = None,
    ) -> HandOutput:
        """Poses the hand.

        Args:
            rot: (..., 3) axis-angle (or (..., 6) 6D) global rotation about the wrist.
            pose: (..., 45) axis-angle or (..., 90) 6D pose of MANO joints 1..15.
            trans: (..., 3) wrist position, metres.
            shape: (10,) or (..., 10) shape parameters; ``None`` for the adult mean.

        Returns:
            The :class:`HandOutput` with leading dims ``(...)``.

        Raises:
            InvalidArgumentError: an argument has the wrong shape.
        """
        a = check_hand_args(rot, pose, trans, shape, self.dtype, self.device)
        sk = self._skeleton(a.shape)
        rg, rp = self._rotations(a.rot, a.pose)
        rw, tw, tips = self._chain(rg, rp, a.trans, sk)
        lead = a.lead
        return HandOutput(
            vertices=self._skin(rw, tw, sk).reshape(*lead, NUM_HAND_VERTICES, 3),
            keypoints=self._keypoints(tw, tips).reshape(*lead, 21, 3),
            joints=tw.reshape(*lead, 16, 3),
            transforms=self._transforms(rw, tw).reshape(*lead, 16, 4, 4),
        )

    def keypoints(
        self,
        rot: torch.Tensor,
        pose: torch.Tensor,
        trans: torch.Tensor,
        shape: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """The 21 keypoints only (skips the mesh; same arguments as :meth:`forward`).

        Returns:
            (..., 21, 3) keypoints in MANO-21 order, metres.
        """
        a = check_hand_args(rot, pose, trans, shape, self.dtype, self.device)
        sk = self._skeleton(a.shape)
        rg, rp = self._rotations(a.rot, a.pose)
        _, tw, tips = self._chain(rg, rp, a.trans, sk)
        return self._keypoints(tw, tips).reshape(*a.lead, 21, 3)

    def rest_joints(self, shape: torch.Tensor | None = None) -> torch.Tensor:
        """Rest joint centres in the hand frame.

        Args:
            shape: (10,) or (..., 10) shape parameters, or ``None``.

        Returns:
            (..., 16, 3) joint centres (``(16, 3)`` for ``None`` or a (10,) shape), metres.
        """
        if shape is None:
            return self._skeleton(None).joints[0]
        return anatomy.rest_skeleton(
            torch.as_tensor(shape, dtype=self.dtype, device=self.device)
        ).joints
