"""A dataset split spoken in tokens: each sequence's keyframe tokens and prompt inputs.

:func:`build_corpus` runs the frozen tokenizer over the keyframes of every sequence of a split
(the sequence rule of :mod:`policies.lm.sequences`) and gathers what the prompts need (the object
cloud at the first joint state, the joint features, the instruction and the environments' task
sentence for the same goal) and what evaluation compares against (the real keyframes' keypoints
and joint values). :func:`load_corpus` caches it as ``<cache>/<split>.npz``, written atomically
and keyed by the tokenizer's checksum, the dataset's manifest and the rule, so a run that resumes
or a second run on the same data skips the tokenisation.
"""

from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass, fields
from typing import Any

import numpy as np
import torch

from haoi_envs.data.schema import (
    CATEGORY,
    GOAL,
    HAND_POSE,
    HAND_ROT,
    HAND_SHAPE,
    HAND_TRANS,
    INSTANCE,
    INSTRUCTION,
    JOINT,
    KEYPOINTS,
    OBJECT_J,
    OBJECT_Q,
    TASK,
    TIMESTEP,
    VARIANT,
    motion_start,
)
from haoi_envs.envs.manipulation_task import instruction as task_sentence
from policies.lm.conditioning import object_inputs
from policies.lm.config import LMConfig
from policies.lm.errors import LMInputError
from policies.lm.sequences import keyframe_indices

CORPUS_VERSION = 2
"""2: the object cloud, joint features and instruction facts read at ``object_q[0]`` (1: at
the synthesis's ``start``)."""
TOKENIZE_CHUNK = 128
"""Sequences tokenised per tokenizer call."""


@dataclass(frozen=True)
class Corpus:
    """S sequences of one split as keyframe tokens and prompt inputs (padded to K_max).

    Attributes:
        tokens: (S, K_max, columns) int64 keyframe tokens (zeros past each length).
        lengths: (S,) int64 keyframes K of each sequence.
        keypoints: (S, K_max, 21, 3) float32 real keyframe keypoints, object frame, m.
        joint_value: (S, K_max) float32 real moved-joint value per keyframe, rad or m.
        points: (S, N, 5) float32 object cloud at the first joint state (see conditioning).
        joint_feats: (S, 17) float32 joint features.
        start: (S,) moved joint's start value; lo, hi: (S,) its limits; goal: (S,) its goal.
        revolute: (S,) bool.
        joint: (S,) int64 moved joint index.
        object_id: (S,) int64 index into ``object_keys``.
        object_keys: (category, instance, variant) of each distinct object.
        instruction: S dataset instructions.
        task_instruction: S environment task sentences for the same goal.
        category: S categories.
        shape: (S, 10) float32 hand shape.
        index: (S,) int64 index of the sequence in its dataset split.
        num_source_frames: (S,) int64 frames T of each source sequence.
        timestep: seconds between source frames.
    """

    tokens: np.ndarray
    lengths: np.ndarray
    keypoints: np.ndarray
    joint_value: np.ndarray
    points: np.ndarray
    joint_feats: np.ndarray
    start: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    goal: np.ndarray
    revolute: np.ndarray
    joint: np.ndarray
    object_id: np.ndarray
    object_keys: list
    instruction: list
    task_instruction: list
    category: list
    shape: np.ndarray
    index: np.ndarray
    num_source_frames: np.ndarray
    timestep: float

    def __len__(self) -> int:
        return int(self.lengths.shape[0])

    def sequence_tokens(self, i: int) -> torch.Tensor:
        """(K, columns) tokens of sequence i."""
        return torch.from_numpy(self.tokens[i, : int(self.lengths[i])])


_TEXT = ("instruction", "task_instruction", "category")


def _cache_key(
    data_root: str, split: str, tokenizer_sha: str, config: LMConfig, search: int
) -> str:
    with open(os.path.join(data_root, "manifest.json"), "rb") as f:
        manifest = hashlib.sha256(f.read()).hexdigest()
    rule = {
        "v": CORPUS_VERSION,
        "split": split,
        "tokenizer": tokenizer_sha,
        "manifest": manifest,
        "stride": config.frame_stride,
        "max": config.max_frames,
        "points": config.object_points,
        "search": search,
        "columns": list(config.token_names),
    }
    return hashlib.sha256(json.dumps(rule, sort_keys=True).encode()).hexdigest()[:16]


def build_corpus(
    dataset, tokenizer, config: LMConfig, search: int = 8, progress: bool = False
) -> Corpus:
    """Tokenises every sequence of a :class:`~haoi_envs.data.HaoiLangDataset` split.

    Args:
        dataset: the split.
        tokenizer: the frozen :class:`~policies.tokenizer.Tokenizer`.
        config: the language model's configuration (sequence rule, cloud size).
        search: the tokenizer's encoder search (``Tokenizer.encode``).
        progress: show a progress bar.

    Raises:
        LMInputError: an empty split.
    """
    from policies.tokenizer.frames import FrameBatch

    S = len(dataset)
    if S == 0:
        raise LMInputError("data", f"the {dataset.split!r} split holds no sequences")
    bank = tokenizer.objects
    rows: list[dict] = []
    keys: list = []
    key_id: dict = {}
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(total=S, desc=f"tokenise {dataset.split}", unit="seq")
    for c0 in range(0, S, TOKENIZE_CHUNK):
        chunk = [dataset.raw(i) for i in range(c0, min(S, c0 + TOKENIZE_CHUNK))]
        cols: dict[str, list] = {
            k: [] for k in ("rot", "pose", "trans", "shape", "jv", "q", "obj", "joint")
        }
        jmax = max(d[OBJECT_Q].shape[1] for d in chunk)
        for k, d in enumerate(chunk):
            key = (str(d[CATEGORY]), int(d[INSTANCE]), str(d[VARIANT] or ""))
            b_idx = bank.add_key(key)
            if key not in key_id:
                key_id[key] = len(keys)
                keys.append(key)
            obj = bank.objects[b_idx]
            T = d[HAND_ROT].shape[0]
            kf = keyframe_indices(T, config.frame_stride, config.max_frames)
            K = len(kf)
            j = int(d[JOINT])
            cols["rot"].append(d[HAND_ROT][kf])
            cols["pose"].append(d[HAND_POSE][kf])
            cols["trans"].append(d[HAND_TRANS][kf])
            cols["shape"].append(np.broadcast_to(d[HAND_SHAPE], (K, 10)))
            cols["jv"].append(d[OBJECT_J][kf])
            cols["q"].append(np.pad(d[OBJECT_Q][kf], ((0, 0), (0, jmax - d[OBJECT_Q].shape[1]))))
            cols["obj"].append(np.full(K, b_idx))
            cols["joint"].append(np.full(K, j))
            oi = object_inputs(obj, j, motion_start(d), config.object_points)
            goal = float(np.asarray(d[GOAL])[j])
            rows.append(
                {
                    "K": K,
                    "keypoints": d[KEYPOINTS][kf],
                    "joint_value": d[OBJECT_Q][kf, j],
                    "points": oi.points,
                    "joint_feats": oi.joint,
                    "start": oi.start,
                    "lo": oi.lo,
                    "hi": oi.hi,
                    "goal": goal,
                    "revolute": oi.revolute,
                    "joint": j,
                    "object_id": key_id[key],
                    "instruction": str(d[INSTRUCTION]),
                    "task_instruction": task_sentence(obj, str(d[TASK]), j, goal, oi.lo),
                    "category": key[0],
                    "shape": np.asarray(d[HAND_SHAPE], dtype=np.float32),
                    "index": c0 + k,
                    "T": T,
                    "timestep": float(d[TIMESTEP]),
                }
            )

        def cat(name: str, dtype=np.float32) -> torch.Tensor:
            return torch.as_tensor(np.concatenate(cols[name]).astype(dtype))  # noqa: B023

        batch = FrameBatch(
            cat("rot"),
            cat("pose"),
            cat("trans"),
            cat("shape"),
            cat("jv"),
            cat("q"),
            cat("obj", np.int64),
            bank,
            cat("joint", np.int64),
        )
        tok = tokenizer.model.encode(batch, search=search).cpu().numpy()
        off = 0
        for r in rows[c0:]:
            r["tokens"] = tok[off : off + r["K"]]
            off += r["K"]
        if bar is not None:
            bar.update(len(chunk))
    if bar is not None:
        bar.close()
    kmax = max(r["K"] for r in rows)
    n = len(tokenizer.config.token_names)

    def padded(name: str, tail: tuple, dtype) -> np.ndarray:
        out = np.zeros((S, kmax, *tail), dtype=dtype)
        for i, r in enumerate(rows):
            out[i, : r["K"]] = r[name]
        return out

    return Corpus(
        tokens=padded("tokens", (n,), np.int64),
        lengths=np.array([r["K"] for r in rows], dtype=np.int64),
        keypoints=padded("keypoints", (21, 3), np.float32),
        joint_value=padded("joint_value", (), np.float32),
        points=np.stack([r["points"] for r in rows]),
        joint_feats=np.stack([r["joint_feats"] for r in rows]),
        **{
            k: np.array([r[k] for r in rows], dtype=np.float64)
            for k in ("start", "lo", "hi", "goal")
        },
        revolute=np.array([r["revolute"] for r in rows], dtype=bool),
        joint=np.array([r["joint"] for r in rows], dtype=np.int64),
        object_id=np.array([r["object_id"] for r in rows], dtype=np.int64),
        object_keys=keys,
        instruction=[r["instruction"] for r in rows],
        task_instruction=[r["task_instruction"] for r in rows],
        category=[r["category"] for r in rows],
        shape=np.stack([r["shape"] for r in rows]),
        index=np.array([r["index"] for r in rows], dtype=np.int64),
        num_source_frames=np.array([r["T"] for r in rows], dtype=np.int64),
        timestep=float(rows[0]["timestep"]),
    )


def save_corpus(path: str, corpus: Corpus) -> None:
    """Writes a corpus to ``path`` (.npz) atomically."""
    from haoi_envs.atomic import atomic_savez

    arrays = {}
    for f in fields(Corpus):
        v = getattr(corpus, f.name)
        if f.name in _TEXT:
            arrays[f.name] = np.array(v, dtype=object).astype(str)
        elif f.name == "object_keys":
            arrays[f.name] = np.array([json.dumps(list(k)) for k in v]).astype(str)
        else:
            arrays[f.name] = np.asarray(v)
    atomic_savez(path, arrays)


def read_corpus(path: str) -> Corpus:
    """Reads :func:`save_corpus` output (no pickle)."""
    with np.load(path, allow_pickle=False) as z:
        kw: dict[str, Any] = {}
        for f in fields(Corpus):
            v = z[f.name]
            if f.name in _TEXT:
                kw[f.name] = [str(s) for s in v]
            elif f.name == "object_keys":
                kw[f.name] = [tuple(json.loads(str(s))) for s in v]
            elif f.name == "timestep":
                kw[f.name] = float(v)
            else:
                kw[f.name] = v
    return Corpus(**kw)


def load_corpus(
    data_root: str,
    split: str,
    tokenizer,
    tokenizer_sha: str,
    config: LMConfig,
    cache_dir: str | None,
    search: int = 8,
    progress: bool = False,
    categories=None,
) -> Corpus:
    """The corpus of a split, from the cache when its key matches, else built (and cached).

    Raises:
        LMInputError: an empty split (named, with the splits that hold sequences).
    """
    from haoi_envs.data import HaoiLangDataset

    ds = HaoiLangDataset(data_root, split=split, categories=categories)
    if len(ds) == 0:
        sizes = {
            s: len(HaoiLangDataset(data_root, split=s, categories=categories))
            for s in ("train", "val", "test")
        }
        raise LMInputError(
            "data",
            f"the {split!r} split of {data_root!r} holds no sequences "
            f"(sequences per split: {sizes}); build more instances per category",
        )
    path = None
    if cache_dir is not None:
        cats = "all" if categories is None else "-".join(sorted(categories))
        key = _cache_key(data_root, split, tokenizer_sha, config, search)
        path = os.path.join(cache_dir, f"{split}-{cats}-{key}.npz")
        if os.path.isfile(path):
            try:
                return read_corpus(path)
            except (OSError, ValueError, KeyError):  # unreadable or older: rebuild it
                pass
    corpus = build_corpus(ds, tokenizer, config, search=search, progress=progress)
    if path is not None:
        os.makedirs(os.path.dirname(path), exist_ok=True)
        save_corpus(path, corpus)
    return corpus
