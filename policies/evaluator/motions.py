"""Motions as the evaluator reads them: keyframe keypoints, the moved joint, the instruction.

A :class:`MotionSet` holds S motions of K keyframes each (the language model's sequence rule,
:mod:`policies.lm.sequences`), in the object's frame. Real motions come from a dataset split
(:func:`load_motions`, no tokenizer involved); generated ones keep the real motions' instructions
and objects and replace the motion (:meth:`MotionSet.replace`).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass
from typing import Any

import numpy as np

from haoi_envs.constants import CATEGORIES
from haoi_envs.data.schema import (
    CATEGORY,
    HAND_POSE,
    HAND_ROT,
    HAND_SHAPE,
    HAND_TRANS,
    INSTANCE,
    INSTRUCTION,
    JOINT,
    KEYPOINTS,
    OBJECT_Q,
    START,
    VARIANT,
)
from policies.evaluator.errors import EvaluatorInputError
from policies.lm.instruction import facts_vector, parse_instruction
from policies.lm.sequences import keyframe_indices

PRISMATIC_UNIT_M = 0.1
"""Prismatic joint changes are read in units of 10 cm (revolute ones in rad), near unit scale."""
MOTION_DIM = 3 + 60 + 1 + 1
"""Per-keyframe motion features: wrist (3), fingers from the wrist (20 x 3), joint change (1),
revolute flag (1)."""


@dataclass(frozen=True)
class MotionSet:
    """S motions at K keyframes.

    Attributes:
        keypoints: (S, K, 21, 3) float32 hand keypoints, object frame, m.
        joint_delta: (S, K) float32 moved joint minus its start value, rad or m.
        revolute: (S,) bool, whether the moved joint is revolute.
        category: S category names.
        instruction: S instructions.
        facts: (S, FACTS_DIM) float32 the instruction's parsed numbers
            (:func:`policies.lm.instruction.facts_vector`) against the joint's start and limits.
        object_keys: S (category, instance, variant) keys of the objects.
        joint: (S,) int64 moved joint index.
        start: (S, J_max) float64 joint values at the start (zero-padded).
        rot: (S, K, 3) float32 wrist rotations (axis-angle), or ``None`` when only keypoints
            are known.
        pose: (S, K, 45) float32 finger pose, or ``None``.
        trans: (S, K, 3) float32 wrist translations, m, or ``None``.
        shape: (S, 10) float32 hand shapes, or ``None``.
    """

    keypoints: np.ndarray
    joint_delta: np.ndarray
    revolute: np.ndarray
    category: list
    instruction: list
    facts: np.ndarray
    object_keys: list
    joint: np.ndarray
    start: np.ndarray
    rot: np.ndarray | None = None
    pose: np.ndarray | None = None
    trans: np.ndarray | None = None
    shape: np.ndarray | None = None

    def __post_init__(self) -> None:
        S = len(self.category)
        kp = np.asarray(self.keypoints)
        if kp.ndim != 4 or kp.shape[0] != S or kp.shape[2:] != (21, 3):
            raise EvaluatorInputError(
                "keypoints", f"expected ({S}, K, 21, 3), got {tuple(kp.shape)}"
            )
        if np.asarray(self.joint_delta).shape != kp.shape[:2]:
            raise EvaluatorInputError(
                "joint_delta", f"expected {kp.shape[:2]}, got {np.asarray(self.joint_delta).shape}"
            )
        for name in ("instruction", "object_keys"):
            if len(getattr(self, name)) != S:
                raise EvaluatorInputError(
                    name, f"expected {S} entries, got {len(getattr(self, name))}"
                )
        unknown = sorted(set(self.category) - set(CATEGORIES))
        if unknown:
            raise EvaluatorInputError("category", f"unknown {unknown}; valid: {list(CATEGORIES)}")

    def __len__(self) -> int:
        return len(self.category)

    @property
    def num_frames(self) -> int:
        """Keyframes K per motion."""
        return int(self.keypoints.shape[1])

    def take(self, idx) -> MotionSet:
        """The motions at ``idx`` (an index array)."""
        idx = np.asarray(idx, dtype=np.int64)
        return MotionSet(
            keypoints=self.keypoints[idx],
            joint_delta=self.joint_delta[idx],
            revolute=self.revolute[idx],
            category=[self.category[i] for i in idx],
            instruction=[self.instruction[i] for i in idx],
            facts=self.facts[idx],
            object_keys=[self.object_keys[i] for i in idx],
            joint=self.joint[idx],
            start=self.start[idx],
            **{k: None if getattr(self, k) is None else getattr(self, k)[idx] for k in _PARAMS},
        )

    @property
    def has_hand(self) -> bool:
        """Whether the hand's parameters (not only its keypoints) are known."""
        return all(getattr(self, k) is not None for k in _PARAMS)

    def hand_params(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Motion i's hand: (K, 3) ``rot``, (K, 45) ``pose``, (K, 3) ``trans``, (10,) ``shape``.

        Raises:
            EvaluatorInputError: the motions hold only keypoints (see :attr:`has_hand`).
        """
        if self.rot is None or self.pose is None or self.trans is None or self.shape is None:
            raise EvaluatorInputError("motions", "need the hand's parameters, not only keypoints")
        return self.rot[i], self.pose[i], self.trans[i], self.shape[i]

    def replace(
        self,
        keypoints: np.ndarray,
        joint_delta: np.ndarray,
        rot: np.ndarray | None = None,
        pose: np.ndarray | None = None,
        trans: np.ndarray | None = None,
    ) -> MotionSet:
        """The same instructions, objects and hand shapes with other motions (generated ones)."""
        f32 = lambda a: None if a is None else np.asarray(a, np.float32)  # noqa: E731
        return dataclasses.replace(
            self,
            keypoints=np.asarray(keypoints, np.float32),
            joint_delta=np.asarray(joint_delta, np.float32),
            rot=f32(rot),
            pose=f32(pose),
            trans=f32(trans),
        )

    def motion_features(self) -> np.ndarray:
        """(S, K, :data:`MOTION_DIM`) float32 inputs of the motion encoder."""
        kp = np.asarray(self.keypoints, np.float32)
        wrist = kp[:, :, 0]
        fingers = (kp[:, :, 1:] - wrist[:, :, None]).reshape(*kp.shape[:2], 60)
        unit = np.where(self.revolute, 1.0, PRISMATIC_UNIT_M)[:, None]
        dq = (np.asarray(self.joint_delta, np.float32) / unit)[..., None]
        rev = np.broadcast_to(self.revolute[:, None, None], dq.shape).astype(np.float32)
        # Fingers are a few cm from the wrist: scaled by 10 to sit near the wrist's scale.
        return np.concatenate([wrist, 10.0 * fingers, dq, rev], -1).astype(np.float32)

    def category_index(self) -> np.ndarray:
        """(S,) int64 index of each category in :data:`~haoi_envs.constants.CATEGORIES`."""
        return np.asarray([CATEGORIES.index(c) for c in self.category], dtype=np.int64)


@functools.lru_cache(maxsize=256)
def motion_object(key: tuple):
    """The articulated object of a motion's ``(category, instance, variant)`` key (cached)."""
    from haoi_envs.objects import make_object

    return make_object(key[0], int(key[1]), variant=key[2] or None)


_PARAMS = ("rot", "pose", "trans", "shape")
_FRAME_COLUMNS = (0, 1, 9, 10, 11)
"""Per-keyframe columns of a row in :func:`load_motions` (keypoints, joint change, rot, pose,
trans)."""


def resample(a: np.ndarray, K: int) -> np.ndarray:
    """A (L, ...) sequence at K evenly spaced frames (the nearest frame; L may differ from K).

    Keeps the first and the last frame; a shorter sequence repeats frames, a longer one skips.
    """
    idx = np.round(np.linspace(0, len(a) - 1, K)).astype(int)
    return np.asarray(a)[idx]


def joint_facts(instruction: str, start: float, lo: float, hi: float, revolute: bool) -> np.ndarray:
    """(FACTS_DIM,) the instruction's numbers against the moved joint (see ``facts_vector``)."""
    return facts_vector(parse_instruction(instruction), start, lo, hi, revolute)


def load_motions(
    data_root: str,
    split: str,
    frame_stride: int,
    max_frames: int,
    limit: int | None = None,
    progress: bool = False,
    frames: int | None = None,
) -> MotionSet:
    """The real motions of a dataset split at the given keyframe rule.

    Sequences whose keyframe counts differ are compared time-normalised: each is resampled
    (:func:`resample`) to ``frames`` keyframes, by default the split's largest count.

    Args:
        data_root: the HAOI-Lang dataset directory.
        split: ``"train"``, ``"val"`` or ``"test"``.
        frame_stride: source frames per keyframe.
        max_frames: keyframes at most.
        limit: at most this many sequences (evenly spaced), or all.
        progress: show a progress bar.
        frames: keyframes K of every motion (default: the split's largest count).

    Raises:
        EvaluatorInputError: an empty split.
    """
    from haoi_envs.data import HaoiLangDataset

    ds = HaoiLangDataset(data_root, split=split)
    n = len(ds)
    if n == 0:
        sizes = {s: len(HaoiLangDataset(data_root, split=s)) for s in ("train", "val", "test")}
        raise EvaluatorInputError(
            "split",
            f"the {split!r} split of {data_root!r} holds no sequences (sequences per split: "
            f"{sizes}); build more instances per category",
        )
    idx = np.arange(n) if limit is None or limit >= n else np.linspace(0, n - 1, limit).round()
    rows: list[tuple[Any, ...]] = []
    it = idx.astype(int).tolist()
    if progress:
        from tqdm import tqdm

        it = tqdm(it, desc=f"read {split}", unit="seq")
    jmax = 1
    for i in it:
        d = ds.raw(i)
        obj = ds.object(i)
        j = int(d[JOINT])
        kf = keyframe_indices(d[KEYPOINTS].shape[0], frame_stride, max_frames)
        q = np.asarray(d[OBJECT_Q], np.float64)
        start = np.asarray(d[START], np.float64)
        lo, hi = (float(v) for v in obj.joint_ranges[j])
        rev = obj.joints[j].type == "revolute"
        text = str(d[INSTRUCTION])
        jmax = max(jmax, len(start))
        rows.append(
            (
                d[KEYPOINTS][kf],
                q[kf, j] - start[j],
                rev,
                str(d[CATEGORY]),
                text,
                joint_facts(text, float(start[j]), lo, hi, rev),
                (str(d[CATEGORY]), int(d[INSTANCE]), str(d[VARIANT] or "")),
                j,
                start,
                d[HAND_ROT][kf],
                d[HAND_POSE][kf],
                d[HAND_TRANS][kf],
                d[HAND_SHAPE],
            )
        )
    K = int(frames) if frames else max(len(r[0]) for r in rows)
    rows = [
        tuple(resample(np.asarray(v), K) if k in _FRAME_COLUMNS else v for k, v in enumerate(r))
        for r in rows
    ]
    return MotionSet(
        keypoints=np.stack([r[0] for r in rows]).astype(np.float32),
        joint_delta=np.stack([r[1] for r in rows]).astype(np.float32),
        revolute=np.array([r[2] for r in rows], dtype=bool),
        category=[r[3] for r in rows],
        instruction=[r[4] for r in rows],
        facts=np.stack([r[5] for r in rows]).astype(np.float32),
        object_keys=[r[6] for r in rows],
        joint=np.array([r[7] for r in rows], dtype=np.int64),
        start=np.stack([np.pad(r[8], (0, jmax - len(r[8]))) for r in rows]),
        rot=np.stack([r[9] for r in rows]).astype(np.float32),
        pose=np.stack([r[10] for r in rows]).astype(np.float32),
        trans=np.stack([r[11] for r in rows]).astype(np.float32),
        shape=np.stack([r[12] for r in rows]).astype(np.float32),
    )
