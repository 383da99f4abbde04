"""Reading haoi demonstrations (Minari datasets, :mod:`haoi_envs.demo_format`) for learning.

Demos of ``obs_mode="state"`` give (T + 1, D) observations; those of ``obs_mode="state+points"``
the env's dict observations, read back as a dict of arrays (``state`` (T + 1, D) float64,
``points`` (T + 1, N, 3) and ``point_labels`` (T + 1, N, 2) float32).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from haoi_envs import demo_format as fmt
from haoi_envs.demo_format import DemoFormatError, EpisodeSpec
from haoi_envs.envs.env_observation import OBS_MODES, describe_obs_mode
from policies.imitation.observations import Observations


@dataclass(frozen=True)
class Demo:
    """One demonstration.

    Attributes:
        spec: how to restart its episode.
        observations: (T + 1, D) observations, or for ``state+points`` demos a dict of
            ``state`` (T + 1, D), ``points`` (T + 1, N, 3) and ``point_labels`` (T + 1, N, 2).
        actions: (T, A) expert actions in [-1, 1].
        reference: (R, nu) the expert's per-step actuator targets, m and rad.
    """

    spec: EpisodeSpec
    observations: Observations
    actions: np.ndarray
    reference: np.ndarray


def _env_sizes(env_id: str) -> tuple[int, int]:
    import gymnasium as gym

    import haoi_envs  # noqa: F401

    env = gym.make(env_id)
    try:
        obs_shape, act_shape = env.observation_space.shape, env.action_space.shape
        assert obs_shape is not None and act_shape is not None, "the envs' spaces are Boxes"
        return int(np.prod(obs_shape)), int(np.prod(act_shape))
    finally:
        env.close()


def _observations(obs, obs_mode: str, where: str) -> Observations:
    """A Minari episode's observations as arrays of the layout of ``obs_mode``."""
    if obs_mode == "state":
        if isinstance(obs, dict):
            raise DemoFormatError(
                f"{where} says obs_mode 'state' but stores dict observations; rebuild it"
            )
        return np.asarray(obs, np.float64)
    if not isinstance(obs, dict) or {"state", "points", "point_labels"} - set(obs):
        raise DemoFormatError(
            f"{where} says obs_mode {obs_mode!r} but its observations are not a dict of state, "
            "points and point_labels; rebuild it"
        )
    return {
        "state": np.asarray(obs["state"], np.float64),
        "points": np.asarray(obs["points"], np.float32),
        "point_labels": np.asarray(obs["point_labels"], np.float32),
    }


def demos_obs_mode(demos: list[Demo]) -> tuple[str, int]:
    """The observation mode of loaded demos (:func:`load_demos` gives one mode) and its points N
    (0 for ``"state"``)."""
    obs = demos[0].observations
    if isinstance(obs, dict):
        return "state+points", int(obs["points"].shape[1])
    return "state", 0


def load_category(root: str | os.PathLike, split: str, category: str) -> list[Demo]:
    """The kept demonstrations of one split's category.

    Raises:
        DemoFormatError: no dataset there, a Minari dataset that is not ours, another format
            version, observations/actions whose size differs from the current env's, or
            observations of another layout than the dataset's ``obs_mode``.
    """
    import minari

    path = fmt.dataset_dir(root, split, category)
    if not (path / "metadata.json").is_file():
        have = [
            c for c in fmt.categories_in(root, split) if fmt.dataset_dir(root, split, c).is_dir()
        ]
        raise DemoFormatError(
            f"no {split!r} demos of category {category!r} in {os.fspath(root)!r}; categories with "
            f"{split!r} demos: {', '.join(have) or 'none'} (run `haoi demos build --split {split} "
            f"--categories {category}`)"
        )
    try:
        ds = minari.MinariDataset(path)
    except (ValueError, KeyError, OSError) as e:
        raise DemoFormatError(
            f"{os.fspath(path)!r} is not a readable Minari dataset ({e})"
        ) from None
    meta = ds.storage.metadata
    fmt.check_metadata(meta, repr(os.fspath(path)))
    env_id = meta[fmt.ENV_ID_KEY]
    obs_size, act_size = _env_sizes(env_id)
    if (meta[fmt.OBS_SIZE_KEY], meta[fmt.ACTION_SIZE_KEY]) != (obs_size, act_size):
        raise DemoFormatError(
            f"{os.fspath(path)!r} holds observations of {meta[fmt.OBS_SIZE_KEY]} and actions of "
            f"{meta[fmt.ACTION_SIZE_KEY]} values, but {env_id} now has {obs_size} and "
            f"{act_size}: the demos are of another env version; rebuild them"
        )
    obs_mode, _ = fmt.metadata_obs_mode(meta)
    if obs_mode not in OBS_MODES:
        raise DemoFormatError(
            f"{os.fspath(path)!r} has obs_mode {obs_mode!r}; this haoi reads "
            f"{' and '.join(map(repr, OBS_MODES))} demos"
        )
    out = []
    metas = list(ds.storage.get_episode_metadata(range(ds.total_episodes)))
    for ep, m in zip(ds.iterate_episodes(), metas, strict=True):
        out.append(
            Demo(
                spec=EpisodeSpec.from_json(str(m[fmt.SPEC_KEY])),
                observations=_observations(ep.observations, obs_mode, repr(os.fspath(path))),
                actions=np.asarray(ep.actions, np.float32),
                reference=fmt.read_reference(m[fmt.REFERENCE_KEY]),
            )
        )
    return out


def load_demos(
    root: str | os.PathLike, split: str = "train", categories: tuple[str, ...] = ()
) -> list[Demo]:
    """The kept demonstrations of several categories (``()``: every category in the split).

    Raises:
        DemoFormatError: see :func:`load_category`; also no demos at all in a category, or
            categories whose observation modes or sizes differ (one policy needs one).
    """
    if not Path(root).is_dir():
        raise DemoFormatError(f"demos root {os.fspath(root)!r} is not a directory")
    cats = list(categories) or fmt.categories_in(root, split)
    if not cats:
        raise DemoFormatError(
            f"{os.fspath(root)!r} has no {split!r} demos; build them with `haoi demos build`"
        )
    demos, sizes, modes = [], {}, {}
    for c in cats:
        got = load_category(root, split, c)
        if not got:
            raise DemoFormatError(
                f"category {c!r} has no kept {split!r} demos in {os.fspath(root)!r} (the expert "
                "never made the object follow); build more or leave it out"
            )
        modes[c] = describe_obs_mode(*demos_obs_mode(got))
        obs = got[0].observations
        sizes[c] = (obs["state"] if isinstance(obs, dict) else obs).shape[1]
        demos.extend(got)
    if len(set(modes.values())) > 1:
        raise DemoFormatError(
            f"observation modes differ between categories ({modes}); train one policy per mode "
            "(--categories) or rebuild them with one --obs-mode"
        )
    if len(set(sizes.values())) > 1:
        raise DemoFormatError(
            f"observation sizes differ between categories ({sizes}); train one policy per "
            "group of equal size (--categories)"
        )
    return demos
