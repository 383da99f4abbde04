"""Forward kinematics of an articulated object's part tree (numpy, batched; torch, differentiable).

Each part's pose in the object frame is ``T_parent(q) @ T_rest @ T_joint(q)``: the rest pose
relative to the parent at q = 0, then the part's own joint (if any) in the child frame, exactly
as MuJoCo composes a body with its hinge or slide joint.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import torch

from haoi_envs.errors import InvalidArgumentError, InvalidChoiceError
from haoi_envs.objects.joint_spec import JointSpec
from haoi_envs.objects.part import Part
from haoi_envs.objects.transforms import axis_angle_matrix, axis_angle_matrix_torch


class KinematicTree:
    """Part tree with one optional 1-DoF joint per non-base part.

    Args:
        parts: the parts, parents before children, part 0 the base (``parent is None``).
        joints: the joints; each moves one non-base part.

    Raises:
        InvalidArgumentError: a malformed tree (duplicate names, parent after child, two joints
            on one part, a joint on the base).
        InvalidChoiceError: a parent or joint part that names no part.
    """

    def __init__(self, parts: tuple[Part, ...], joints: tuple[JointSpec, ...]):
        names = [p.name for p in parts]
        if len(set(names)) != len(names):
            raise InvalidArgumentError(f"part names must be unique, got {names}")
        if not parts or parts[0].parent is not None:
            raise InvalidArgumentError("part 0 must be the base, with parent None")
        self.parent = np.full(len(parts), -1, dtype=int)
        for i, p in enumerate(parts[1:], start=1):
            if p.parent not in names:
                raise InvalidChoiceError(f"parent of part {p.name!r}", p.parent, names)
            k = names.index(p.parent)
            if k >= i:
                raise InvalidArgumentError(f"part {p.name!r} comes before its parent {p.parent!r}")
            self.parent[i] = k
        self.rest = np.stack([p.rest_pose for p in parts])  # (P, 4, 4)
        self.joint_of_part = np.full(len(parts), -1, dtype=int)
        jnames = [j.name for j in joints]
        if len(set(jnames)) != len(jnames):
            raise InvalidArgumentError(f"joint names must be unique, got {jnames}")
        for j, spec in enumerate(joints):
            if spec.part not in names:
                raise InvalidChoiceError(f"part of joint {spec.name!r}", spec.part, names)
            k = names.index(spec.part)
            if k == 0:
                raise InvalidArgumentError(f"joint {spec.name!r} moves the fixed base")
            if self.joint_of_part[k] >= 0:
                raise InvalidArgumentError(f"part {spec.part!r} has more than one joint")
            self.joint_of_part[k] = j
        self.joints = joints
        self.num_parts = len(parts)
        self.num_joints = len(joints)

    def check_q(self, q) -> np.ndarray:
        """``q`` as a float array ``(..., J)``; ``None`` means closed (zeros)."""
        if q is None:
            return np.zeros(self.num_joints)
        q = np.asarray(q, dtype=np.float64)
        if q.ndim == 0 or q.shape[-1] != self.num_joints:
            raise InvalidArgumentError(
                f"joint state must have shape (..., {self.num_joints}), got {q.shape}"
            )
        return q

    def joint_transform(self, j: int, qj: np.ndarray) -> np.ndarray:
        """``(..., 4, 4)`` transform of joint ``j`` at values ``qj (...)`` in its child frame."""
        spec = self.joints[j]
        t = np.broadcast_to(np.eye(4), (*qj.shape, 4, 4)).copy()
        if spec.type == "revolute":
            r = axis_angle_matrix(spec.axis, qj)
            t[..., :3, :3] = r
            t[..., :3, 3] = spec.pos - r @ spec.pos
        else:
            t[..., :3, 3] = qj[..., None] * spec.axis
        return t

    def poses(self, q) -> np.ndarray:
        """Part poses in the object frame.

        Args:
            q: ``(..., J)`` joint values (rad / m), or ``None`` for closed.

        Returns:
            ``(..., P, 4, 4)`` poses.
        """
        q = self.check_q(q)
        batch = q.shape[:-1]
        out = np.empty((*batch, self.num_parts, 4, 4))
        for i in range(self.num_parts):
            local = np.broadcast_to(self.rest[i], (*batch, 4, 4))
            j = self.joint_of_part[i]
            if j >= 0:
                local = local @ self.joint_transform(j, q[..., j])
            out[..., i, :, :] = (
                local if self.parent[i] < 0 else out[..., self.parent[i], :, :] @ local
            )
        return out

    def poses_torch(self, q: torch.Tensor) -> torch.Tensor:
        """Torch part poses, differentiable in ``q``: ``(..., J) -> (..., P, 4, 4)``."""
        import torch

        if q.shape[-1] != self.num_joints:
            raise InvalidArgumentError(
                f"joint state must have shape (..., {self.num_joints}), got {tuple(q.shape)}"
            )
        dt = q.dtype
        batch = q.shape[:-1]
        rest = torch.as_tensor(self.rest, dtype=dt)
        out: list[torch.Tensor] = []
        for i in range(self.num_parts):
            local = rest[i].expand(*batch, 4, 4)
            j = self.joint_of_part[i]
            if j >= 0:
                spec = self.joints[j]
                axis = torch.tensor(spec.axis.tolist(), dtype=dt)
                top = torch.zeros(*batch, 3, 4, dtype=dt)
                if spec.type == "revolute":
                    r = axis_angle_matrix_torch(axis, q[..., j])
                    p = torch.tensor(spec.pos.tolist(), dtype=dt)
                    t = p - (r @ p[:, None])[..., 0]
                else:
                    r = torch.eye(3, dtype=dt).expand(*batch, 3, 3)
                    t = q[..., j, None] * axis
                top = torch.cat([r, t[..., None]], -1)
                bottom = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=dt).expand(*batch, 1, 4)
                local = local @ torch.cat([top, bottom], -2)
            out.append(local if self.parent[i] < 0 else out[self.parent[i]] @ local)
        return torch.stack(out, -3)
