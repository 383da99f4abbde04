"""The moved joint of each frame: its rest frame, and the rigid motion of the moved part."""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import NamedTuple

import torch

from haoi_envs.geometry.rotations import axis_angle_to_matrix, matrix_to_rot6d, rot6d_to_matrix
from policies.tokenizer.frames import ObjectBank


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


@dataclass(frozen=True)
class JointContext:
    """Per-frame moved joint (rest frame) of a batch.

    Attributes:
        axis: (N, 3) unit joint axes at rest, object frame.
        origin: (N, 3) a point on each axis, m.
        revolute: (N,) bool joint types.
        anchor: (N, 3) origin of the tokenised translation, m (zero: the object origin).
    """

    axis: torch.Tensor
    origin: torch.Tensor
    revolute: torch.Tensor
    anchor: torch.Tensor  # (N, 3) origin of the tokenised translation (zero: object origin)

    @classmethod
    def of(
        cls, objects: ObjectBank, object_index: torch.Tensor, joint: torch.Tensor, anchored: bool
    ) -> JointContext:
        frames = objects.joint_frames(object_index, joint)
        anchor = objects.anchors(object_index, joint) if anchored else torch.zeros_like(frames[1])
        return cls(*frames, anchor)

    def motion(self, joint_vec: torch.Tensor) -> JointMotion:
        return joint_motion(joint_vec, self.axis, self.origin, self.revolute)

    def take(self, rows: torch.Tensor) -> JointContext:
        """The context of the frames ``rows`` (M,) of this batch."""
        return JointContext(*(getattr(self, f.name)[rows] for f in fields(self)))
