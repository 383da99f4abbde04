"""Per-frame training data: a table of every frame of a split, its objects, and batches.

The tokenizer works on single frames. :class:`FrameTable` flattens the sequences of a
:class:`~haoi_envs.data.HaoiLangDataset` into per-frame tensors; :class:`ObjectBank` holds the
articulated objects they refer to (their canonical point clouds for conditioning, their
differentiable part poses and SDF for the penetration loss); :class:`FrameBatch` is what the
model's ``forward`` takes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
import torch

from haoi_envs.data.schema import (
    CATEGORY,
    HAND_POSE,
    HAND_ROT,
    HAND_SHAPE,
    HAND_TRANS,
    INSTANCE,
    JOINT,
    OBJECT_J,
    OBJECT_Q,
    VARIANT,
)
from policies.tokenizer.errors import TokenizerInputError

POINT_CLOUD_SEED = 0
"""Seed of the object point clouds used for conditioning (fixed: the conditioning is part of
the model's input, so it must not change between training and use)."""
REVOLUTE = "revolute"

ObjectKey = tuple[str, int, str]
"""(category, instance, variant) of an object."""


class ObjectBank:
    """The articulated objects of a dataset, each with its canonical conditioning cloud.

    Args:
        num_points: points per conditioning cloud.
    """

    def __init__(self, num_points: int):
        self.num_points = num_points
        self.keys: list[ObjectKey] = []
        self.objects: list = []
        self._index: dict[ObjectKey, int] = {}
        self._clouds: list[torch.Tensor] = []
        self._joint_rows: list[int] = []  # first row of each object in the joint table
        self._axes: list[np.ndarray] = []
        self._origins: list[np.ndarray] = []
        self._revolute: list[bool] = []
        self._num_joints: list[int] = []
        self._anchors: list[np.ndarray] = []
        self._joint_table: tuple[torch.Tensor, ...] | None = None

    def __len__(self) -> int:
        return len(self.objects)

    def add(self, obj, key: ObjectKey | None = None) -> int:
        """Adds an :class:`~haoi_envs.objects.ArticulatedObject` (once); returns its index."""
        if key is None:
            key = (obj.category, int(obj.instance or 0), obj.variant or "")
        if key in self._index:
            return self._index[key]
        self._index[key] = len(self.objects)
        self.keys.append(key)
        self.objects.append(obj)
        pc = obj.sample_point_cloud(n=self.num_points, q=None, seed=POINT_CLOUD_SEED)
        self._clouds.append(torch.as_tensor(pc.points, dtype=torch.float32))
        self._joint_rows.append(len(self._axes))
        self._num_joints.append(obj.num_joints)
        for j, spec in enumerate(obj.joints):
            self._axes.append(obj.joint_axis_world(j, None))
            self._origins.append(obj.joint_origin_world(j, None))
            self._revolute.append(spec.type == REVOLUTE)
            self._anchors.append(grasp_anchor(obj, spec.part))
        if not obj.joints:  # a static object: a zero axis, so the joint motion is the identity
            self._axes.append(np.zeros(3))
            self._origins.append(np.zeros(3))
            self._revolute.append(True)
            self._anchors.append(np.zeros(3))
        self._joint_table = None
        return self._index[key]

    def add_key(self, key: ObjectKey) -> int:
        """Adds the object ``make_object(category, instance, variant)`` (once)."""
        if key in self._index:
            return self._index[key]
        from haoi_envs.objects import make_object

        return self.add(make_object(key[0], key[1], variant=key[2] or None), key)

    def clouds(self, indices: torch.Tensor | Sequence[int]) -> torch.Tensor:
        """(M, num_points, 3) canonical (closed) point clouds of objects, object frame, m."""
        return torch.stack([self._clouds[int(i)] for i in indices])

    def num_joints(self, index: int) -> int:
        """Number of joints of object ``index``."""
        return self._num_joints[index]

    def check_joints(self, object_index: torch.Tensor, joint: torch.Tensor) -> None:
        """Checks that each frame's ``joint`` is a joint of its object.

        Raises:
            TokenizerInputError: a joint index outside its object's joints.
        """
        counts = torch.as_tensor(self._num_joints, dtype=torch.int64)[object_index.cpu()]
        bad = (joint.cpu() < 0) | (joint.cpu() >= counts.clamp(min=1))
        if bool(bad.any()):
            i = int(bad.nonzero()[0, 0])
            obj = self.objects[int(object_index[i])]
            names = [j.name for j in obj.joints]
            raise TokenizerInputError(
                "joint", f"{int(joint[i])} is not a joint of {obj.name!r}; valid: "
                f"{list(range(len(names)))} ({names})"
            )  # fmt: skip

    def joint_frames(
        self, object_index: torch.Tensor, joint: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The moved joint of each frame, at rest (q = 0), in the object frame.

        Args:
            object_index: (N,) int64 object of each frame.
            joint: (N,) int64 joint index of each frame within its object.

        Returns:
            axis (N, 3) unit axes, origin (N, 3) points on the axes (m), revolute (N,) bool.
        """
        axes, origins, revolute, rows, _ = self._table()
        dev = object_index.device
        row = rows.to(dev)[object_index] + joint
        return axes.to(dev)[row], origins.to(dev)[row], revolute.to(dev)[row]

    def _table(self) -> tuple[torch.Tensor, ...]:
        """(axes, origins, revolute, first row of each object, anchors) of the joint rows, built
        on first use after objects are added."""
        if self._joint_table is None:
            self._joint_table = (
                torch.as_tensor(np.asarray(self._axes, dtype=np.float32).reshape(-1, 3)),
                torch.as_tensor(np.asarray(self._origins, dtype=np.float32).reshape(-1, 3)),
                torch.as_tensor(self._revolute, dtype=torch.bool),
                torch.as_tensor(self._joint_rows, dtype=torch.int64),
                torch.as_tensor(np.asarray(self._anchors, dtype=np.float32).reshape(-1, 3)),
            )
        return self._joint_table

    def anchors(self, object_index: torch.Tensor, joint: torch.Tensor) -> torch.Tensor:
        """(N, 3) grasp anchor of each frame's moved part at rest, object frame, m.

        See :func:`grasp_anchor`; zero for an object without joints.
        """
        _, _, _, rows, anchors = self._table()
        dev = object_index.device
        return anchors.to(dev)[rows.to(dev)[object_index] + joint]


def grasp_anchor(obj, part: str) -> np.ndarray:
    """(3,) where a hand holding ``part`` is expected, at rest, in the object frame (m).

    The mean centre of the part's grasp regions (its handle, edge ...), or the part frame's
    origin if it has none. The tokenizer measures the hand's translation from it, so the
    networks need not find a cabinet's handle from its point cloud before placing the hand.
    """
    pose = obj.part_pose(part, None)
    centers = [r.center for r in obj.grasp_regions if r.part == part]
    local = np.mean(centers, axis=0) if centers else np.zeros(3)
    return pose[:3, :3] @ local + pose[:3, 3]


@dataclass(frozen=True)
class FrameBatch:
    """A batch of N frames (what :meth:`TokenizerModel.forward` takes).

    Attributes:
        rot: (N, 3) wrist rotation, axis-angle, rad.
        pose: (N, 45) finger pose, axis-angle, rad.
        trans: (N, 3) wrist translation, object frame, m.
        shape: (N, 10) hand shape parameters.
        joint_vec: (N, 3) the paper's J: moved joint axis * value (rad or m).
        q: (N, J_max) object joint values, zero-padded.
        object_index: (N,) int64 index into ``objects``.
        objects: the :class:`ObjectBank` the indices refer to.
        joint: (N,) int64 index of the moved joint within each frame's object (``None``:
            joint 0 everywhere).
    """

    rot: torch.Tensor
    pose: torch.Tensor
    trans: torch.Tensor
    shape: torch.Tensor
    joint_vec: torch.Tensor
    q: torch.Tensor
    object_index: torch.Tensor
    objects: ObjectBank
    joint: torch.Tensor | None = None

    def __post_init__(self) -> None:
        n = self.rot.shape[0] if self.rot.ndim >= 1 else -1
        expected = {"rot": (3,), "pose": (45,), "trans": (3,), "shape": (10,), "joint_vec": (3,)}
        for name, tail in expected.items():
            t = getattr(self, name)
            if not isinstance(t, torch.Tensor) or tuple(t.shape) != (n, *tail):
                got = tuple(t.shape) if isinstance(t, torch.Tensor) else type(t).__name__
                raise TokenizerInputError(name, f"expected shape ({n}, {tail[0]}), got {got}")
            if not t.dtype.is_floating_point:
                raise TokenizerInputError(name, f"must be floating point, got {t.dtype}")
        if self.q.ndim != 2 or self.q.shape[0] != n:
            raise TokenizerInputError("q", f"expected ({n}, J), got {tuple(self.q.shape)}")
        if tuple(self.object_index.shape) != (n,) or self.object_index.dtype.is_floating_point:
            raise TokenizerInputError("object_index", f"expected ({n},) integers")
        if n and (
            int(self.object_index.min()) < 0 or int(self.object_index.max()) >= len(self.objects)
        ):
            raise TokenizerInputError("object_index", f"must index {len(self.objects)} objects")
        if self.joint is None:
            object.__setattr__(self, "joint", torch.zeros_like(self.object_index))
        elif tuple(self.joint.shape) != (n,) or self.joint.dtype.is_floating_point:
            raise TokenizerInputError("joint", f"expected ({n},) integers")
        elif n:
            self.objects.check_joints(self.object_index, self.joint)

    def __len__(self) -> int:
        return int(self.rot.shape[0])

    def to(self, device: torch.device | str) -> FrameBatch:
        """The batch with its tensors on ``device``."""
        return replace(self, **{k: getattr(self, k).to(device) for k in _TENSORS})


_TENSORS = ("rot", "pose", "trans", "shape", "joint_vec", "q", "object_index", "joint")


def frames_from_sequence(
    frames: Mapping, obj, bank: ObjectBank | None = None, joint: int | None = None
) -> FrameBatch:
    """A :class:`FrameBatch` of the T frames of one sequence of one object.

    Args:
        frames: a dataset item or any mapping with ``hand_rot`` (T, 3), ``hand_pose`` (T, 45),
            ``hand_trans`` (T, 3); optional ``object_J`` (T, 3) (zeros if absent),
            ``object_q`` (T, J) (zeros), ``hand_shape`` (10,) or (T, 10) (zeros), ``joint``
            (the moved joint's index).
        obj: the :class:`~haoi_envs.objects.ArticulatedObject`.
        bank: the bank to add the object to (a new one of 2048 points if ``None``).
        joint: the moved joint's index, overriding ``frames["joint"]``; with neither, 0.

    Raises:
        TokenizerInputError: a missing key or mismatched shapes.
    """
    if not isinstance(frames, Mapping):
        raise TokenizerInputError("frames", f"must be a mapping of arrays, got {type(frames)}")
    for key in (HAND_ROT, HAND_POSE, HAND_TRANS):
        if key not in frames:
            raise TokenizerInputError(key, "missing from the frames")

    def arr(key: str) -> torch.Tensor:
        v = frames[key]
        if isinstance(v, torch.Tensor):
            return v.detach().to(torch.float32).clone()
        return torch.as_tensor(np.array(v, dtype=np.float32))

    rot = arr(HAND_ROT)
    if rot.ndim != 2 or rot.shape[1] != 3:
        raise TokenizerInputError(HAND_ROT, f"expected (T, 3), got {tuple(rot.shape)}")
    T = rot.shape[0]
    pose, trans = arr(HAND_POSE), arr(HAND_TRANS)
    for key, t, w in ((HAND_POSE, pose, 45), (HAND_TRANS, trans, 3)):
        if tuple(t.shape) != (T, w):
            raise TokenizerInputError(key, f"expected ({T}, {w}), got {tuple(t.shape)}")
    jv = arr(OBJECT_J) if OBJECT_J in frames else torch.zeros(T, 3)
    if tuple(jv.shape) != (T, 3):
        raise TokenizerInputError(OBJECT_J, f"expected ({T}, 3), got {tuple(jv.shape)}")
    nj = obj.num_joints
    q = arr(OBJECT_Q) if OBJECT_Q in frames else torch.zeros(T, nj)
    if q.ndim != 2 or q.shape[0] != T or q.shape[1] < nj:
        raise TokenizerInputError(OBJECT_Q, f"expected ({T}, {nj}), got {tuple(q.shape)}")
    shape = arr(HAND_SHAPE) if HAND_SHAPE in frames else torch.zeros(10)
    if shape.ndim == 1:
        shape = shape[None].expand(T, -1)
    if tuple(shape.shape) != (T, 10):
        raise TokenizerInputError(HAND_SHAPE, f"expected (10,) or ({T}, 10)")
    bank = bank if bank is not None else ObjectBank(2048)
    k = bank.add(obj)
    idx = torch.full((T,), k, dtype=torch.int64)
    if joint is None:
        joint = int(np.asarray(frames[JOINT])) if JOINT in frames else 0
    jidx = torch.full((T,), int(joint), dtype=torch.int64)
    return FrameBatch(rot, pose, trans, shape.contiguous(), jv, q, idx, bank, jidx)


class FrameTable:
    """Every frame of a dataset split as tensors, with the bank of its objects.

    Args:
        dataset: a :class:`~haoi_envs.data.HaoiLangDataset`.
        num_points: points per conditioning cloud.
        max_frames: keep at most this many frames (evenly spaced), ``None`` for all.
    """

    def __init__(self, dataset, num_points: int, max_frames: int | None = None):
        self.objects = ObjectBank(num_points)
        cols: dict[str, list] = {k: [] for k in ("rot", "pose", "trans", "shape", "jv", "q")}
        obj_idx, revolute, joints = [], [], []
        jmax = 1
        for i in range(len(dataset)):
            d = dataset.raw(i)
            key = (str(d[CATEGORY]), int(d[INSTANCE]), str(d[VARIANT] or ""))
            k = self.objects.add_key(key)
            obj = self.objects.objects[k]
            T = d[HAND_ROT].shape[0]
            cols["rot"].append(d[HAND_ROT])
            cols["pose"].append(d[HAND_POSE])
            cols["trans"].append(d[HAND_TRANS])
            cols["shape"].append(np.broadcast_to(d[HAND_SHAPE], (T, 10)))
            cols["jv"].append(d[OBJECT_J])
            cols["q"].append(d[OBJECT_Q])
            jmax = max(jmax, d[OBJECT_Q].shape[1])
            obj_idx.append(np.full(T, k))
            joints.append(np.full(T, int(d[JOINT])))
            jt = obj.joints[int(d[JOINT])].type if obj.num_joints else REVOLUTE
            revolute.append(np.full(T, jt == REVOLUTE))
        if not obj_idx:
            self.n = 0
            z = torch.zeros(0, 3)
            self.rot = self.trans = self.joint_vec = z
            self.pose, self.shape, self.q = (
                torch.zeros(0, 45),
                torch.zeros(0, 10),
                torch.zeros(0, 1),
            )
            self.object_index = torch.zeros(0, dtype=torch.int64)
            self.joint = torch.zeros(0, dtype=torch.int64)
            self.revolute = torch.zeros(0, dtype=torch.bool)
            return

        def cat(name: str) -> torch.Tensor:
            return torch.as_tensor(np.concatenate(cols[name]).astype(np.float32))

        self.rot, self.pose, self.trans = cat("rot"), cat("pose"), cat("trans")
        self.shape, self.joint_vec = cat("shape"), cat("jv")
        qs = [np.pad(q, ((0, 0), (0, jmax - q.shape[1]))) for q in cols["q"]]
        self.q = torch.as_tensor(np.concatenate(qs).astype(np.float32))
        self.object_index = torch.as_tensor(np.concatenate(obj_idx), dtype=torch.int64)
        self.joint = torch.as_tensor(np.concatenate(joints), dtype=torch.int64)
        self.revolute = torch.as_tensor(np.concatenate(revolute))
        if max_frames is not None and len(self.rot) > max_frames:
            keep = torch.linspace(0, len(self.rot) - 1, max_frames).round().long()
            for name in (*_TABLE_TENSORS, "revolute"):
                setattr(self, name, getattr(self, name)[keep])
        self.n = int(self.rot.shape[0])

    def __len__(self) -> int:
        return self.n

    def batch(self, indices: torch.Tensor) -> FrameBatch:
        """The frames at (N,) int64 ``indices`` as a :class:`FrameBatch`."""
        return FrameBatch(
            self.rot[indices],
            self.pose[indices],
            self.trans[indices],
            self.shape[indices],
            self.joint_vec[indices],
            self.q[indices],
            self.object_index[indices],
            self.objects,
            self.joint[indices],
        )


_TABLE_TENSORS = ("rot", "pose", "trans", "shape", "joint_vec", "q", "object_index", "joint")
