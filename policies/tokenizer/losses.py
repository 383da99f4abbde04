"""The articulation-aware objective's terms: mesh reconstruction, penetration, joint state."""

from __future__ import annotations

import torch

from policies.tokenizer.frames import ObjectBank


def mesh_loss(pred: torch.Tensor, target: torch.Tensor, unit_m: float) -> torch.Tensor:
    """Mean squared vertex distance, in ``unit_m`` units squared.

    Args:
        pred: (N, V, 3) predicted vertices, m.
        target: (N, V, 3) ground-truth vertices, m.
        unit_m: length unit of the loss, m (0.01: cm^2).
    """
    return ((pred - target) / unit_m).pow(2).sum(-1).mean()


def object_signed_distances(
    vertices: torch.Tensor, q: torch.Tensor, object_index: torch.Tensor, objects: ObjectBank
) -> torch.Tensor:
    """Signed distance (negative inside) of hand vertices to their frame's object.

    Args:
        vertices: (N, V, 3) hand vertices in the object frame, m.
        q: (N, J_max) object joint values (each object uses its first ``num_joints`` columns).
        object_index: (N,) index into ``objects``.
        objects: the bank of objects.

    Returns:
        (N, V) metres, differentiable in ``vertices``.
    """
    out = vertices.new_zeros(vertices.shape[:2])
    for k in torch.unique(object_index).tolist():
        sel = (object_index == k).nonzero().flatten()
        obj = objects.objects[k]
        poses = obj.part_poses_torch(q[sel, : obj.num_joints].to(vertices.dtype))
        out = out.index_put((sel,), obj.signed_distance_torch(vertices[sel], poses))
    return out


def penetration_loss(signed_distance: torch.Tensor, unit_m: float) -> torch.Tensor:
    """The paper's L_pen: mean squared distance to the surface of the vertices inside.

    Args:
        signed_distance: (N, V) signed distances of the hand vertices, m (negative inside).
        unit_m: length unit of the loss, m.

    Returns:
        Scalar; zero when no vertex is inside.
    """
    inside = signed_distance < 0
    depth = (signed_distance.clamp(max=0.0) / unit_m).pow(2)
    return depth.sum() / inside.sum().clamp(min=1)


def joint_loss(
    pred: torch.Tensor, target: torch.Tensor, unit: torch.Tensor | float = 1.0
) -> torch.Tensor:
    """The paper's L_joint: squared error of J, summed over its 3 components, batch mean.

    Args:
        pred: (N, 3) decoded J, rad or m.
        target: (N, 3) true J.
        unit: (N, 1) or scalar unit of each frame's error (rad or m), so revolute and
            prismatic joints weigh alike.
    """
    return ((pred - target) / unit).pow(2).sum(-1).mean()
