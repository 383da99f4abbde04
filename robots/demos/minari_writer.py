"""Writing one split's category of demonstrations as a Minari dataset, atomically."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np

from haoi_envs import demo_format as fmt
from haoi_envs.cli.outputs import make_dirs
from haoi_envs.envs.env_observation import space_obs_mode
from haoi_envs.errors import InvalidArgumentError


def _replace_dir(tmp: Path, final: Path) -> None:
    """Moves directory ``tmp`` to ``final``, replacing an existing one (old one removed after)."""
    old = None
    if final.exists():
        old = final.with_name(f".{final.name}.old-{os.getpid()}")
        os.replace(final, old)
    os.replace(tmp, final)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def episode_observations(observations, observation_space: gym.Space):
    """An episode's observations as Minari stores them under ``observation_space``.

    Args:
        observations: (T + 1, D) values (a Box space), or a dict of (T + 1, ...) arrays per key
            of a Dict space (``state``, ``points``, ``point_labels``).
        observation_space: the env's observation space.

    Returns:
        (T + 1, D) float64, or a dict of arrays of each key's dtype (Minari writes a Dict
        space's keys as their own HDF5 datasets).

    Raises:
        InvalidArgumentError: a dict for a Box space, or an array or other keys for a Dict one.
    """
    if not isinstance(observation_space, gym.spaces.Dict):
        if isinstance(observations, dict):
            raise InvalidArgumentError(
                f"observations of keys {sorted(observations)} for the Box observation space "
                "of an obs_mode='state' env"
            )
        return np.asarray(observations, dtype=np.float64)
    keys = sorted(observation_space.spaces)
    if not isinstance(observations, dict) or sorted(observations) != keys:
        got = sorted(observations) if isinstance(observations, dict) else "one array"
        raise InvalidArgumentError(
            f"observations of a Dict observation space need the keys {keys}, got {got}"
        )
    return {k: np.asarray(observations[k], dtype=observation_space[k].dtype) for k in keys}


def write_minari(
    root: str | os.PathLike,
    split: str,
    category: str,
    env_id: str,
    episodes: Sequence[dict],
    observation_space: gym.Space,
    action_space: gym.Space,
    config_json: str,
) -> Path:
    """Writes the kept episodes of a split's category as a Minari dataset (HDF5 backend).

    Args:
        root: the demos root.
        split: dataset split.
        category: object category.
        env_id: the episodes' Gymnasium id.
        episodes: dicts with ``observations`` (T + 1, D) (or, for a Dict observation space, a
            dict of arrays: :func:`episode_observations`), ``actions`` (T, A), ``rewards``,
            ``terminations``, ``truncations`` (T,), ``reference`` (R, nu) and ``spec``
            (:class:`~haoi_envs.demo_format.EpisodeSpec`).
        observation_space: the env's observation space.
        action_space: the env's action space.
        config_json: the build config, stored in the dataset metadata.

    Returns:
        The dataset directory (``DEMOS/<split>/<category>``), written to a temporary directory
        and renamed into place.
    """
    import minari
    from minari.data_collector import EpisodeBuffer
    from minari.dataset.minari_storage import MinariStorage

    obs_mode, num_points = space_obs_mode(observation_space)
    state_space = (
        observation_space["state"]
        if isinstance(observation_space, gym.spaces.Dict)
        else observation_space
    )
    final = fmt.dataset_dir(root, split, category)
    make_dirs(final.parent)
    tmp = Path(tempfile.mkdtemp(prefix=f".{category}.tmp-", dir=final.parent))
    try:
        storage = MinariStorage.new(
            tmp,
            observation_space=observation_space,
            action_space=action_space,
            env_spec=gym.spec(env_id),
            data_format="hdf5",
        )
        noise = float(json.loads(config_json).get("noise", 0.0)) if config_json else 0.0
        dart = (
            f"; DART: the env executed each action with Gaussian noise of std {noise:g} added, "
            "and the stored actions are the expert's at the visited states"
            if noise > 0
            else ""
        )
        storage.update_metadata(
            {
                "dataset_id": f"haoi/{category}-{split}-v{fmt.FORMAT_VERSION}",
                "minari_version": minari.__version__,
                "algorithm_name": "retargeted tracking expert" + (" (DART)" if noise > 0 else ""),
                "description": "ShadowHand demonstrations tracked from retargeted HAOI-Lang "
                "sequences (haoi demos build); layout: haoi_envs.demo_format" + dart,
                fmt.FORMAT_KEY: fmt.FORMAT_NAME,
                fmt.VERSION_KEY: fmt.FORMAT_VERSION,
                fmt.ENV_ID_KEY: env_id,
                fmt.SPLIT_KEY: split,
                fmt.CATEGORY_KEY: category,
                fmt.OBS_SIZE_KEY: int(np.prod(state_space.shape or (0,))),
                fmt.ACTION_SIZE_KEY: int(np.prod(action_space.shape or (0,))),
                fmt.OBS_MODE_KEY: obs_mode,
                fmt.NUM_POINTS_KEY: num_points,
                "haoi_build_config": config_json,
            }
        )
        buffers = [
            EpisodeBuffer(
                id=k,
                observations=episode_observations(e["observations"], observation_space),
                actions=np.asarray(e["actions"], dtype=np.float32),
                rewards=list(np.asarray(e["rewards"], dtype=np.float64)),
                terminations=list(np.asarray(e["terminations"], dtype=bool)),
                truncations=list(np.asarray(e["truncations"], dtype=bool)),
                infos={},
            )
            for k, e in enumerate(episodes)
        ]
        if buffers:
            storage.update_episodes(buffers)
            storage.update_episode_metadata(
                [
                    {fmt.SPEC_KEY: e["spec"].to_json(), **fmt.reference_metadata(e["reference"])}
                    for e in episodes
                ],
                range(len(episodes)),
            )
        _replace_dir(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return final
