"""The on-disk format of haoi demonstrations (Minari datasets) and how to restart their episodes.

``haoi demos build`` (``robots.demos``) writes, and the learners of ``policies.imitation`` read,
this layout; neither imports the other, both import this module.

Layout of a demos root ``DEMOS``::

    DEMOS/<split>/<category>/    a Minari dataset (HDF5): metadata.json, main_data.hdf5
    DEMOS/<split>/<category>.episodes.jsonl   every attempted episode (kept or not), one JSON a line
    DEMOS/parts/<split>/<category>/<index>.npz  one file per processed sequence (resume state)
    DEMOS/<split>/build_config.json          the build settings (robots.demos.DemoBuildConfig)

Each Minari episode is one kept demonstration of ``T`` steps: ``observations`` (T + 1, D) float64
(the env's ``obs_mode="state"``; with ``obs_mode="state+points"`` a dict of ``state`` (T + 1, D)
float64, ``points`` (T + 1, N, 3) and ``point_labels`` (T + 1, N, 2) float32, the env's Dict
observation space), ``actions`` (T, A) float32 in [-1, 1], ``rewards``, ``terminations``,
``truncations`` (T,). Its
episode metadata (HDF5 attributes) holds the :class:`EpisodeSpec` fields (``spec_json``) and
``reference`` (R, nu) float64: the expert's per-step actuator targets (m, rad), so a learner can
relabel any state at step t with ``env.tracking_action(reference[min(t, R - 1)])`` (DAgger)
without the retargeter. The dataset metadata carries :data:`FORMAT_KEY` = :data:`FORMAT_NAME`,
:data:`VERSION_KEY` = :data:`FORMAT_VERSION`, the env id, split, category, the state's size D
(:data:`OBS_SIZE_KEY`), the observation mode (:data:`OBS_MODE_KEY`) and its points N
(:data:`NUM_POINTS_KEY`, 0 for ``"state"``; datasets without it are ``"state"`` ones).
"""

from __future__ import annotations

import json
import os
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from haoi_envs.errors import HaoiError

FORMAT_NAME = "haoi-demos"
"""Value of the dataset metadata key :data:`FORMAT_KEY` in every haoi demos dataset."""
FORMAT_VERSION = 1
"""Version of this layout; readers refuse any other."""
FORMAT_KEY = "haoi_format"
VERSION_KEY = "haoi_format_version"
ENV_ID_KEY = "haoi_env_id"
SPLIT_KEY = "haoi_split"
CATEGORY_KEY = "haoi_category"
OBS_SIZE_KEY = "haoi_obs_size"
ACTION_SIZE_KEY = "haoi_action_size"
OBS_MODE_KEY = "haoi_obs_mode"
NUM_POINTS_KEY = "haoi_num_points"
SPEC_KEY = "spec_json"
"""Episode metadata key: the :class:`EpisodeSpec` as JSON."""
REFERENCE_KEY = "reference"
"""Episode metadata key: (R, nu) the expert's per-step actuator targets, m and rad (a long
episode's in row blocks, :func:`reference_metadata`)."""
REFERENCE_BLOCK_BYTES = 48_000
"""The most bytes of the reference in one HDF5 attribute: an attribute must stay under 64 KiB,
so a longer reference is stored as ``reference/0``, ``reference/1``, ... row blocks."""
PARTS_DIR = "parts"


class DemoFormatError(HaoiError, ValueError):
    """A demos directory or dataset that is missing, not ours, or of another version or size."""


@dataclass(frozen=True)
class EpisodeSpec:
    """Everything needed to restart a demonstration's episode in its environment.

    Attributes:
        env_id: Gymnasium id, e.g. ``haoi_envs/Laptop-Shadow-v0``.
        env_kwargs: keyword arguments of ``gymnasium.make`` (instance, variant, task, target,
            joint, terminate_on_success ...), JSON values.
        start: (J,) object joint values at the start, rad or m.
        goal: (J,) goal joint values, rad or m.
        hand_qpos: (nh,) hand joint positions at the start (the reference's first frame), m, rad.
        instruction: the sentence of the source sequence.
        source_index: index of the source sequence in its split of the dataset.
        split: the dataset split of the source.
        category: object category.
        max_steps: the episode's step budget (reference length plus a hold).
        kept: whether the expert made the object follow (the env's ``success``).
    """

    env_id: str
    env_kwargs: dict[str, Any]
    start: tuple[float, ...]
    goal: tuple[float, ...]
    hand_qpos: tuple[float, ...]
    instruction: str
    source_index: int
    split: str
    category: str
    max_steps: int
    kept: bool = False
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> str:
        """The spec as one line of JSON."""
        return json.dumps(asdict(self), sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> EpisodeSpec:
        """Parses :meth:`to_json` output.

        Raises:
            DemoFormatError: not a JSON object with this class's fields.
        """
        try:
            d = json.loads(text)
            d["start"], d["goal"] = tuple(d["start"]), tuple(d["goal"])
            d["hand_qpos"] = tuple(d["hand_qpos"])
            return cls(**d)
        except (TypeError, ValueError, KeyError) as e:
            raise DemoFormatError(f"not an episode spec ({e}): {text[:120]!r}") from None

    def replace(self, **changes: Any) -> EpisodeSpec:
        """A copy with some fields changed."""
        d = asdict(self)
        d.update(changes)
        return EpisodeSpec(**d)


def make_env(spec: EpisodeSpec, **overrides: Any):
    """``gymnasium.make`` of the spec's env (with its kwargs, updated by ``overrides``)."""
    import gymnasium as gym

    import haoi_envs  # noqa: F401  (registers the ids)

    kwargs = dict(spec.env_kwargs)
    kwargs.update(overrides)
    return gym.make(spec.env_id, max_episode_steps=spec.max_steps, **kwargs)


def reset_to(env, spec: EpisodeSpec, seed: int | None = 0):
    """Resets ``env`` to the spec's start: object at ``start``, goal ``goal``, hand at
    ``hand_qpos``.

    The reset seed also picks the target grasp region (in the observation); demos are recorded
    with seed 0, the default, so a restarted episode observes what its demo did.

    The env's task is replaced by one with the spec's start and goal (its joint, tolerance and
    instruction kept), then ``reset(options={"hand_qpos": ...})`` places the hand.

    Returns:
        ``(observation, info)`` of the reset.

    Raises:
        DemoFormatError: the spec's start, goal or hand configuration do not fit the env.
    """
    from dataclasses import replace

    u = env.unwrapped
    start = np.asarray(spec.start, dtype=np.float64)
    goal = np.asarray(spec.goal, dtype=np.float64)
    if start.shape != u.task.start.shape or goal.shape != u.task.goal.shape:
        raise DemoFormatError(
            f"episode spec of {spec.env_id} has start {start.shape} and goal {goal.shape}; the "
            f"env's object has {u.task.start.shape[0]} joints"
        )
    u.task = replace(u.task, start=start, goal=goal)
    return env.reset(seed=seed, options={"hand_qpos": np.asarray(spec.hand_qpos, np.float64)})


def dataset_dir(root: str | os.PathLike, split: str, category: str) -> Path:
    """``DEMOS/<split>/<category>``: the Minari dataset of a split's category."""
    return Path(root) / split / category


def episodes_file(root: str | os.PathLike, split: str, category: str) -> Path:
    """``DEMOS/<split>/<category>.episodes.jsonl``: every attempted episode's spec."""
    return Path(root) / split / f"{category}.episodes.jsonl"


def categories_in(root: str | os.PathLike, split: str) -> list[str]:
    """Categories with an episodes file in a split of a demos root (sorted)."""
    d = Path(root) / split
    if not d.is_dir():
        return []
    return sorted(p.name[: -len(".episodes.jsonl")] for p in d.glob("*.episodes.jsonl"))


def read_episode_specs(root: str | os.PathLike, split: str, category: str) -> list[EpisodeSpec]:
    """Every attempted episode of a split's category (kept or not).

    Raises:
        DemoFormatError: no episodes file (naming the categories that have one).
    """
    path = episodes_file(root, split, category)
    if not path.is_file():
        have = categories_in(root, split)
        raise DemoFormatError(
            f"no {split!r} episodes of category {category!r} in {os.fspath(root)!r}; categories "
            f"with {split!r} episodes: {', '.join(have) or 'none'} (run `haoi demos build "
            f"--split {split} --categories {category}`)"
        )
    return [EpisodeSpec.from_json(line) for line in path.read_text().splitlines() if line.strip()]


def check_metadata(metadata: dict, where: str) -> None:
    """Raises :class:`DemoFormatError` unless ``metadata`` is a haoi demos dataset's, this
    version's."""
    if metadata.get(FORMAT_KEY) != FORMAT_NAME:
        raise DemoFormatError(
            f"{where} is a Minari dataset but not a haoi demos dataset (no {FORMAT_KEY}="
            f"{FORMAT_NAME!r} in its metadata); build one with `haoi demos build`"
        )
    version = metadata.get(VERSION_KEY)
    if version != FORMAT_VERSION:
        raise DemoFormatError(
            f"{where} has haoi demos format version {version!r}; this haoi reads version "
            f"{FORMAT_VERSION} only: rebuild it with `haoi demos build`"
        )


def metadata_obs_mode(metadata: dict) -> tuple[str, int]:
    """The observation mode of a haoi demos dataset's metadata and its points N (0 for
    ``"state"``; datasets written before the mode was recorded are ``"state"`` ones)."""
    mode = str(metadata.get(OBS_MODE_KEY, "state"))
    return mode, int(metadata.get(NUM_POINTS_KEY, 0)) if mode == "state+points" else 0


def reference_metadata(reference: np.ndarray) -> dict[str, np.ndarray]:
    """Episode metadata entries that store a (R, nu) reference: one array, or row blocks of at
    most :data:`REFERENCE_BLOCK_BYTES` each under ``reference/<k>`` (which Minari's reader
    gives back as a dict)."""
    ref = np.asarray(reference, dtype=np.float64)
    row_bytes = max(ref[:1].nbytes, 1)
    rows = max(REFERENCE_BLOCK_BYTES // row_bytes, 1)
    if len(ref) <= rows:
        return {REFERENCE_KEY: ref}
    starts = range(0, len(ref), rows)
    return {f"{REFERENCE_KEY}/{k}": ref[s : s + rows] for k, s in enumerate(starts)}


def read_reference(value) -> np.ndarray:
    """The (R, nu) reference of an episode's metadata entry (an array, or the row blocks of
    :func:`reference_metadata` as a ``{"0": ..., "1": ...}`` dict)."""
    if isinstance(value, dict):
        blocks = [value[k] for k in sorted(value, key=int)]
        return np.concatenate([np.asarray(b, dtype=np.float64) for b in blocks])
    return np.asarray(value, dtype=np.float64)
