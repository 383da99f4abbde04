"""The HAOI-Lang dataset schema: version, every key, and the per-sequence record.

One sequence is one manipulation episode of T frames: a MANO-like hand grasps a part of an
articulated object and opens or closes one of its joints. Every position is in the object's
canonical frame (its base fixed at the origin, z up), in metres; angles in radians.

Keys are module constants (``HAND_ROT`` = ``"hand_rot"`` ...) so the writer, the reader and the
tests never spell a key twice. :data:`FRAME_FIELDS` lists the per-frame arrays,
:data:`SEQUENCE_FIELDS` the per-sequence arrays, :data:`TEXT_FIELDS` the strings.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np

from haoi_envs.constants import CATEGORIES, JOINT_TYPES, NUM_KEYPOINTS, TASKS
from haoi_envs.data.errors import InvalidRecordError
from haoi_envs.errors import InvalidChoiceError, check_choice

SCHEMA_VERSION = 1
"""Version of the on-disk layout; readers refuse any other (``SchemaVersionError``)."""

NUM_HAND_POSE = 45
"""MANO pose parameters: 15 joints x 3 axis-angle."""
NUM_HAND_SHAPE = 10
"""MANO shape parameters."""
NUM_HAND_QPOS = 27
"""MANO-like hand joints in the simulator: 6 wrist then 21 finger hinges."""

# Per-frame arrays (leading dimension T, the frame count).
HAND_ROT = "hand_rot"
HAND_POSE = "hand_pose"
HAND_TRANS = "hand_trans"
KEYPOINTS = "keypoints"
HAND_QPOS = "hand_qpos"
OBJECT_Q = "object_q"
OBJECT_J = "object_J"
CONTACTS = "contacts"
PENETRATION = "penetration"

# Per-sequence arrays and numbers.
HAND_SHAPE = "hand_shape"
JOINT = "joint"
START = "start"
GOAL = "goal"
GRASP_POINT = "grasp_point"
GRASP_DIR = "grasp_dir"
SEED = "seed"
TIMESTEP = "timestep"
INSTANCE = "instance"

# Per-sequence strings.
CATEGORY = "category"
VARIANT = "variant"
TASK = "task"
GRASP_PART = "grasp_part"
GRASP_REGION = "grasp_region"
GRASP_LABEL = "grasp_label"
CAPTION = "caption"
INSTRUCTION = "instruction"

# Derived keys produced by the reader.
NUM_FRAMES = "num_frames"
MASK = "mask"

REJECT_GRASP_FAILED = "grasp_failed"
REJECT_GOAL_NOT_REACHED = "goal_not_reached"
REJECT_LOST_CONTACT = "lost_contact"
REJECT_PENETRATION = "penetration"
REJECT_DIVERGED = "diverged"
REJECTION_REASONS: tuple[str, ...] = (
    REJECT_GRASP_FAILED,
    REJECT_GOAL_NOT_REACHED,
    REJECT_LOST_CONTACT,
    REJECT_PENETRATION,
    REJECT_DIVERGED,
)
"""Why a synthesised attempt was not kept (one reason per attempt, the first that applied)."""

SPLITS: tuple[str, ...] = ("train", "val", "test")
"""Dataset splits; an instance belongs to exactly one."""


@dataclass(frozen=True)
class FieldSpec:
    """Shape and dtype of one array key.

    Attributes:
        key: the dataset key.
        shape: the shape, with ``"T"`` for the frame count and ``"J"`` for the object's joint
            count, e.g. ``("T", 21, 3)``.
        dtype: the stored dtype (``"float32"``, ``"float64"``, ``"int32"`` or ``"int64"``).
        doc: meaning and unit.
    """

    key: str
    shape: tuple[int | str, ...]
    dtype: str
    doc: str


FRAME_FIELDS: tuple[FieldSpec, ...] = (
    FieldSpec(HAND_ROT, ("T", 3), "float32", "wrist global orientation, axis-angle, rad"),
    FieldSpec(HAND_POSE, ("T", NUM_HAND_POSE), "float32", "MANO finger pose, axis-angle, rad"),
    FieldSpec(HAND_TRANS, ("T", 3), "float32", "wrist translation, m"),
    FieldSpec(KEYPOINTS, ("T", NUM_KEYPOINTS, 3), "float32", "MANO-21 keypoints, m"),
    FieldSpec(HAND_QPOS, ("T", NUM_HAND_QPOS), "float32", "simulator hand joints, m and rad"),
    FieldSpec(OBJECT_Q, ("T", "J"), "float32", "object joint values, rad or m"),
    FieldSpec(OBJECT_J, ("T", 3), "float32", "moved joint: axis * angle (rad) or * slide (m)"),
    FieldSpec(CONTACTS, ("T",), "int32", "hand-object contact count"),
    FieldSpec(PENETRATION, ("T",), "float32", "deepest hand-object penetration, m (>= 0)"),
)
"""Arrays with one row per frame."""

SEQUENCE_FIELDS: tuple[FieldSpec, ...] = (
    FieldSpec(HAND_SHAPE, (NUM_HAND_SHAPE,), "float32", "MANO shape parameters"),
    FieldSpec(
        START,
        ("J",),
        "float64",
        "object joint values the synthesis set before the hand closed on the part, rad or m "
        "(the recorded motion begins at object_q[0]: motion_start)",
    ),
    FieldSpec(GOAL, ("J",), "float64", "goal joint values, rad or m"),
    FieldSpec(GRASP_POINT, (3,), "float64", "grasp point on the part surface at the start, m"),
    FieldSpec(GRASP_DIR, (3,), "float64", "grasp direction D = p - g (centre of mass), m"),
)
"""Arrays with one value per sequence."""

INT_FIELDS: tuple[str, ...] = (INSTANCE, JOINT, SEED)
"""Integer scalars per sequence."""
FLOAT_FIELDS: tuple[str, ...] = (TIMESTEP,)
"""Float scalars per sequence (``timestep``: seconds between frames)."""
TEXT_FIELDS: tuple[str, ...] = (
    CATEGORY,
    VARIANT,
    TASK,
    GRASP_PART,
    GRASP_REGION,
    GRASP_LABEL,
    CAPTION,
    INSTRUCTION,
)
"""String fields per sequence."""

_FLOAT_KINDS = "fiu"  # float, signed and unsigned int may become floats
_INT_KINDS = "iu"


def _coerce_array(spec: FieldSpec, value, T: int | None, J: int | None) -> np.ndarray:
    """Validates one array against its spec and returns a read-only copy in the stored dtype."""
    try:
        arr = np.asarray(value)
    except Exception as e:
        raise InvalidRecordError(spec.key, f"cannot be read as an array ({e})") from e
    kinds = _INT_KINDS if spec.dtype.startswith("int") else _FLOAT_KINDS
    if arr.dtype.kind not in kinds:
        raise InvalidRecordError(
            spec.key, f"expected dtype {spec.dtype} (or a compatible numeric one), got {arr.dtype}"
        )
    dims = {"T": T, "J": J}
    expected = tuple(dims[d] if isinstance(d, str) else d for d in spec.shape)
    if arr.ndim != len(expected) or any(
        e is not None and e != g for e, g in zip(expected, arr.shape, strict=False)
    ):
        shown = tuple(d if isinstance(d, int) else f"{d}={dims[d]}" for d in spec.shape)
        raise InvalidRecordError(spec.key, f"expected shape {shown}, got {arr.shape}")
    out = np.array(arr, dtype=spec.dtype, copy=True)
    if out.dtype.kind == "f" and not np.isfinite(out).all():
        bad = np.argwhere(~np.isfinite(out))[:3].tolist()
        raise InvalidRecordError(spec.key, f"has NaN or infinite values (first at {bad})")
    out.flags.writeable = False
    return out


@dataclass(frozen=True, eq=False)
class SequenceRecord:
    """One manipulation sequence of T frames, validated on construction.

    Arrays are converted to their stored dtype (:data:`FRAME_FIELDS`, :data:`SEQUENCE_FIELDS`),
    copied and made read-only. Positions are in the object's canonical frame, metres.

    Attributes:
        hand_rot: (T, 3) wrist orientation, axis-angle, rad.
        hand_pose: (T, 45) MANO finger pose, axis-angle, rad.
        hand_trans: (T, 3) wrist translation, m.
        keypoints: (T, 21, 3) MANO-21 keypoints, m.
        hand_qpos: (T, 27) simulator hand joints (6 wrist: slides m, Euler hinges rad; 21
            finger hinges rad).
        object_q: (T, J) object joint values, rad or m.
        object_J: (T, 3) the moved joint as a vector: axis (object frame) * angle (revolute, rad)
            or * displacement (prismatic, m).
        contacts: (T,) number of hand-object contacts.
        penetration: (T,) deepest hand-object penetration, m (0: none).
        hand_shape: (10,) MANO shape parameters.
        category: object category (``haoi_envs.constants.CATEGORIES``).
        instance: instance index.
        variant: object variant (e.g. ``"door"``, ``"drawer"``).
        joint: index of the moved joint.
        task: ``"open"`` or ``"close"``.
        start: (J,) joint values at the start, rad or m.
        goal: (J,) goal joint values, rad or m.
        grasp_point: (3,) grasp point p on the part surface at the start, m.
        grasp_part: name of the grasped part.
        grasp_region: name of the grasp region.
        grasp_label: the region's caption label, e.g. ``"front edge"``.
        grasp_dir: (3,) grasp direction D = p - g (g: object centre of mass at the start), m.
        caption: a sentence that describes what happens.
        instruction: the same as a directive from an instructor to an executor.
        seed: the seed that produced this sequence.
        timestep: time between frames, s.
    """

    hand_rot: np.ndarray
    hand_pose: np.ndarray
    hand_trans: np.ndarray
    keypoints: np.ndarray
    hand_qpos: np.ndarray
    object_q: np.ndarray
    object_J: np.ndarray
    contacts: np.ndarray
    penetration: np.ndarray
    hand_shape: np.ndarray
    category: str
    instance: int
    variant: str
    joint: int
    task: str
    start: np.ndarray
    goal: np.ndarray
    grasp_point: np.ndarray
    grasp_part: str
    grasp_region: str
    grasp_label: str
    grasp_dir: np.ndarray
    caption: str
    instruction: str
    seed: int
    timestep: float

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        rot = np.asarray(self.hand_rot)
        if rot.ndim != 2 or rot.shape[0] < 1:
            raise InvalidRecordError(HAND_ROT, f"expected shape (T>=1, 3), got {rot.shape}")
        T = int(rot.shape[0])
        q = np.asarray(self.object_q)
        if q.ndim != 2 or q.shape[1] < 1:
            raise InvalidRecordError(OBJECT_Q, f"expected shape (T={T}, J>=1), got {q.shape}")
        J = int(q.shape[1])
        for spec in FRAME_FIELDS + SEQUENCE_FIELDS:
            set_(self, spec.key, _coerce_array(spec, getattr(self, spec.key), T, J))
        for key in TEXT_FIELDS:
            v = getattr(self, key)
            if not isinstance(v, str):
                raise InvalidRecordError(key, f"expected a string, got {type(v).__name__}")
        for key in INT_FIELDS:
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, int | np.integer):
                raise InvalidRecordError(key, f"expected an integer, got {v!r}")
            set_(self, key, int(v))
        ts = self.timestep
        if isinstance(ts, bool) or not isinstance(ts, float | int | np.floating | np.integer):
            raise InvalidRecordError(TIMESTEP, f"expected a number of seconds, got {ts!r}")
        if not (math.isfinite(float(ts)) and float(ts) > 0):
            raise InvalidRecordError(TIMESTEP, f"expected a positive finite number, got {ts!r}")
        set_(self, TIMESTEP, float(ts))
        for key, what, choices in (
            (CATEGORY, "category", CATEGORIES),
            (TASK, "task", TASKS),
            (JOINT, "joint index", tuple(range(J))),
        ):
            try:
                check_choice(what, getattr(self, key), choices)
            except InvalidChoiceError as e:
                raise InvalidRecordError(key, str(e)) from e
        if self.instance < 0:
            raise InvalidRecordError(
                INSTANCE, f"expected a non-negative index, got {self.instance}"
            )
        if (self.penetration < 0).any():
            raise InvalidRecordError(PENETRATION, "expected depths >= 0 (metres)")
        if (self.contacts < 0).any():
            raise InvalidRecordError(CONTACTS, "expected counts >= 0")
        if not self.caption.strip():
            raise InvalidRecordError(CAPTION, "is empty")

    @property
    def num_frames(self) -> int:
        """T, the number of frames."""
        return int(self.hand_rot.shape[0])

    @property
    def num_joints(self) -> int:
        """J, the number of object joints."""
        return int(self.object_q.shape[1])

    def arrays(self) -> dict[str, np.ndarray]:
        """The per-frame and per-sequence arrays by key."""
        return {s.key: getattr(self, s.key) for s in FRAME_FIELDS + SEQUENCE_FIELDS}

    def to_dict(self) -> dict:
        """Every field by key (arrays as read-only numpy arrays)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


def joint_vector(axis: np.ndarray, q: np.ndarray) -> np.ndarray:
    """The paper's joint vector J per frame: the unit axis scaled by the joint value.

    Args:
        axis: (3,) joint axis in the object frame (normalised here).
        q: (T,) joint values, rad (revolute) or m (prismatic).

    Returns:
        (T, 3) ``axis * q``.
    """
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    return np.asarray(q, dtype=np.float64)[:, None] * a[None, :]


def motion_start(record) -> np.ndarray:
    """(J,) the object's joint values when a recorded motion begins, rad or m, float64.

    This is ``object_q[0]``, the state the caption and the instruction describe the motion from
    ("by 9 degrees" is ``object_q[-1] - object_q[0]``). :data:`START` is the state the synthesis
    set before the hand closed on the part, and closing the grasp may move the part: in the
    default build by up to 0.6 rad on scissors and 0.4 rad on eyeglasses. Anything that asks for
    a recorded instruction's motion again (the language model's benchmarks, its verification)
    starts the object here.

    Args:
        record: a :class:`SequenceRecord` or a mapping of its keys (``HaoiLangDataset.raw``).
    """
    q = record[OBJECT_Q] if isinstance(record, Mapping) else record.object_q
    return np.asarray(q[0], dtype=np.float64).copy()


def check_joint_type(joint_type: str) -> None:
    """Raises ``InvalidChoiceError`` unless ``joint_type`` is revolute or prismatic."""
    check_choice("joint type", joint_type, JOINT_TYPES)


@dataclass(frozen=True)
class RejectedAttempt:
    """A synthesised attempt that was not kept, and why.

    Attributes:
        reason: one of :data:`REJECTION_REASONS`.
        seed: the attempt's seed.
        task: ``"open"`` or ``"close"``.
        joint: index of the joint it tried to move.
        grasp_region: name of the grasp region it used (``""`` if none).
        detail: a short note, e.g. ``"reached 0.41 of 0.70 rad"``.
    """

    reason: str
    seed: int
    task: str
    joint: int
    grasp_region: str = ""
    detail: str = ""

    def __post_init__(self) -> None:
        check_choice("rejection reason", self.reason, REJECTION_REASONS)
        check_choice("task", self.task, TASKS)
