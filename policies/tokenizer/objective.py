"""The tokenizer's objective: the paper's mesh, penetration, joint and commitment terms."""

from __future__ import annotations

from typing import TYPE_CHECKING, cast

import torch

from policies.tokenizer.frames import FrameBatch
from policies.tokenizer.losses import (
    joint_loss,
    mesh_loss,
    object_signed_distances,
    penetration_loss,
)
from policies.tokenizer.pieces import NUM_POSE_AA

if TYPE_CHECKING:
    from policies.tokenizer.model import TokenizerLoss, TokenizerModel, TokenizerOutput


def tokenizer_objective(
    model: TokenizerModel,
    b: FrameBatch,
    out: TokenizerOutput,
    commits: dict[str, torch.Tensor],
    shape: torch.Tensor | None,
) -> TokenizerLoss:
    """The weighted objective of a reconstruction ``out`` of the frames ``b``.

    Terms (unweighted, in ``TokenizerLoss.terms``): ``global`` (the coarse rigid hand's mesh
    against the true rigid hand), ``local`` (the coarse posed hand), ``refine`` (the final hand),
    ``penetration`` (the final hand's depth inside the object at the frame's joint state),
    ``joint`` (J), ``commit`` and ``commit_<codebook>``; weights from the model's config.
    """
    from policies.tokenizer.model import TokenizerLoss

    c = model.config
    zero45 = torch.zeros(len(b), NUM_POSE_AA, device=b.rot.device)
    with torch.no_grad():
        gt_rigid = model.hand(b.rot, zero45, b.trans, shape).vertices
        gt_full = model.hand(b.rot, b.pose, b.trans, shape).vertices
    u = c.length_unit_m
    terms: dict[str, torch.Tensor] = {}
    terms["global"] = mesh_loss(
        model.hand(out.coarse_rot6d, zero45, out.coarse_trans, shape).vertices, gt_rigid, u
    )
    lv = model.hand(out.coarse_rot6d, out.local_pose6d, out.coarse_trans, shape).vertices
    terms["local"] = mesh_loss(lv, gt_full, u)
    if c.num_refine:
        terms["refine"] = mesh_loss(out.vertices, gt_full, u)
    sd = object_signed_distances(out.vertices, b.q, b.object_index, b.objects)
    terms["penetration"] = penetration_loss(sd, u)
    if c.has_joint:
        assert b.joint is not None and out.joint_vec is not None, "has_joint decodes J"
        _, _, revolute = b.objects.joint_frames(b.object_index, b.joint)
        terms["joint"] = joint_loss(out.joint_vec, b.joint_vec, model._joint_scale(revolute))
    for book, value in commits.items():
        terms[f"commit_{book}"] = value
    # Never empty (<g> and <l> always commit), so a tensor, not sum()'s start 0.
    terms["commit"] = cast(torch.Tensor, sum(commits.values()))
    weights = {"global": c.weight_global, "local": c.weight_local, "refine": c.weight_refine,
               "penetration": c.weight_penetration, "joint": c.weight_joint,
               "commit": c.weight_commit}  # fmt: skip
    total = cast(torch.Tensor, sum(weights[k] * v for k, v in terms.items() if k in weights))
    return TokenizerLoss(total, terms)
