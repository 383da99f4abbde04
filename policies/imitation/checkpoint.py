"""Saving and loading imitation policies: ``RUN/model.zip`` (stable-baselines3 PPO) and
``RUN/policy.safetensors`` + ``RUN/policy.json`` (no unpickling).

A policy of ``obs_mode="state"`` demos is an SB3 ``ActorCriticPolicy`` (``"MlpPolicy"``) on the
flat observation with a :class:`~policies.imitation.features.StandardizedFlatten`; one of
``obs_mode="state+points"`` demos a ``MultiInputActorCriticPolicy`` (``"MultiInputPolicy"``) on
the env's ``Dict`` observation with a
:class:`~policies.imitation.point_features.StatePointsExtractor`. ``policy.json`` records the mode
(``obs_mode``, ``num_points``; files without it are ``"state"`` ones), the state's size and the
point MLP's widths.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy, MultiInputActorCriticPolicy

from haoi_envs.atomic import atomic_write
from haoi_envs.envs.env_observation import OBS_MODES, observation_space, space_obs_mode
from policies.imitation.config import POINT_NET_ARCH
from policies.imitation.errors import ImitationError
from policies.imitation.features import StandardizedFlatten
from policies.imitation.observations import Observations, state_size
from policies.imitation.point_features import StatePointsExtractor

WEIGHTS_FILE = "policy.safetensors"
POLICY_CONFIG_FILE = "policy.json"
MODEL_FILE = "model.zip"
POLICY_FORMAT_VERSION = 1


def policy_kwargs(
    net_arch: Sequence[int],
    log_std_init: float,
    observation_space: gym.Space | None = None,
    point_net_arch: Sequence[int] = POINT_NET_ARCH,
) -> dict:
    """The ``ActorCriticPolicy`` keyword arguments of every imitation policy.

    Args:
        net_arch: hidden widths of the policy and value networks.
        log_std_init: initial log std of the Gaussian.
        observation_space: the observations' space; a ``Dict`` (``obs_mode="state+points"``)
            gets a :class:`StatePointsExtractor` with ``point_net_arch``, a Box or ``None`` a
            :class:`StandardizedFlatten`.
        point_net_arch: widths of the point MLP (``Dict`` spaces).
    """
    kw = {
        "net_arch": {"pi": list(net_arch), "vf": list(net_arch)},
        "activation_fn": torch.nn.Tanh,
        "features_extractor_class": StandardizedFlatten,
        "log_std_init": float(log_std_init),
        "ortho_init": True,
    }
    if isinstance(observation_space, gym.spaces.Dict):
        kw["features_extractor_class"] = StatePointsExtractor
        kw["features_extractor_kwargs"] = {"point_net_arch": [int(w) for w in point_net_arch]}
    return kw


def sb3_policy_name(observation_space: gym.Space) -> str:
    """The SB3 algorithms' policy name for a space: ``"MultiInputPolicy"`` for a ``Dict``,
    ``"MlpPolicy"`` for a Box."""
    return "MultiInputPolicy" if isinstance(observation_space, gym.spaces.Dict) else "MlpPolicy"


def _spaces(obs_size: int, act_size: int) -> tuple[gym.spaces.Box, gym.spaces.Box]:
    obs = gym.spaces.Box(-np.inf, np.inf, (obs_size,), np.float64)
    act = gym.spaces.Box(-1.0, 1.0, (act_size,), np.float32)
    return obs, act


def make_policy(
    obs_size: int, act_size: int, net_arch: tuple[int, ...], log_std_init: float, lr: float
) -> ActorCriticPolicy:
    """A fresh policy for flat observations of ``obs_size`` and actions of ``act_size``."""
    obs, act = _spaces(obs_size, act_size)
    return ActorCriticPolicy(obs, act, lambda _: lr, **policy_kwargs(net_arch, log_std_init))


def make_policy_for(
    observation_space: gym.Space,
    act_size: int,
    net_arch: tuple[int, ...],
    log_std_init: float,
    lr: float,
    point_net_arch: Sequence[int] = POINT_NET_ARCH,
) -> ActorCriticPolicy:
    """A fresh policy for an env's observation space: :func:`make_policy` for a flat Box, a
    ``MultiInputActorCriticPolicy`` with a :class:`StatePointsExtractor` for the ``Dict`` of
    ``obs_mode="state+points"``."""
    if not isinstance(observation_space, gym.spaces.Dict):
        obs_size = int(np.prod(observation_space.shape or (0,)))
        return make_policy(obs_size, act_size, net_arch, log_std_init, lr)
    _, act = _spaces(0, act_size)
    kw = policy_kwargs(net_arch, log_std_init, observation_space, point_net_arch)
    return MultiInputActorCriticPolicy(observation_space, act, lambda _: lr, **kw)


def set_statistics(policy: ActorCriticPolicy, observations: Observations) -> None:
    """Sets the standardisation of a policy's features extractor from the demos' (N, D)
    observations (or their dict of ``state+points`` arrays)."""
    extractor = policy.features_extractor
    if isinstance(extractor, StatePointsExtractor) and isinstance(observations, dict):
        extractor.set_statistics(observations)
    elif isinstance(extractor, StandardizedFlatten) and not isinstance(observations, dict):
        extractor.set_statistics(observations)
    else:
        raise ImitationError(
            f"a {type(extractor).__name__} cannot be standardised with "
            f"{'dict' if isinstance(observations, dict) else 'flat'} observations"
        )


def _atomic_bytes(path: Path, write) -> None:
    atomic_write(path, write, suffix=path.suffix)


def save_policy(run: str | os.PathLike, policy: ActorCriticPolicy, meta: dict) -> None:
    """Writes ``policy.safetensors``, ``policy.json`` and ``model.zip`` (atomically each).

    Args:
        run: the run directory.
        policy: the trained policy.
        meta: JSON facts stored in ``policy.json`` (``net_arch``, ``log_std_init``,
            ``env_ids``, ``algo`` ...); the sizes and the observation mode (``obs_mode``,
            ``num_points``, and ``point_net_arch`` for ``state+points``) are added here.
    """
    from safetensors.torch import save_file
    from stable_baselines3 import PPO

    run = Path(run)
    run.mkdir(parents=True, exist_ok=True)
    # The shared features extractor appears under three names: store a copy under each.
    state = {k: v.detach().cpu().clone().contiguous() for k, v in policy.state_dict().items()}
    _atomic_bytes(run / WEIGHTS_FILE, lambda p: save_file(state, p))
    info = dict(meta)
    space, act_shape = policy.observation_space, policy.action_space.shape
    assert act_shape is not None, "the policy's actions are a Box"
    obs_mode, num_points = space_obs_mode(space)
    info.update(
        format_version=POLICY_FORMAT_VERSION,
        obs_size=state_size(space),
        act_size=int(act_shape[0]),
        obs_mode=obs_mode,
        num_points=num_points,
    )
    point_net_arch: Sequence[int] = POINT_NET_ARCH
    if isinstance(policy.features_extractor, StatePointsExtractor):
        point_net_arch = policy.features_extractor.point_net_arch
        info["point_net_arch"] = list(point_net_arch)
    text = json.dumps(info, sort_keys=True, indent=1)
    _atomic_bytes(run / POLICY_CONFIG_FILE, lambda p: Path(p).write_text(text))

    class _Spaces(gym.Env):
        observation_space = policy.observation_space
        action_space = policy.action_space

    kw = policy_kwargs(meta["net_arch"], meta["log_std_init"], space, point_net_arch)
    ppo = PPO(
        sb3_policy_name(space), _Spaces(), policy_kwargs=kw, n_steps=64, batch_size=64,
        device="cpu", seed=0,
    )  # fmt: skip
    ppo.policy.load_state_dict(policy.state_dict())
    _atomic_bytes(run / MODEL_FILE, lambda p: ppo.save(p))


def load_policy(run: str | os.PathLike) -> tuple[ActorCriticPolicy, dict]:
    """Loads a policy from ``policy.safetensors`` + ``policy.json`` (no pickle).

    Returns:
        The policy (eval mode, CPU) and the JSON facts.

    Raises:
        ImitationError: no such files, another policy format version, or an unknown
            observation mode.
    """
    from safetensors.torch import load_file

    run = Path(run)
    cfg, weights = run / POLICY_CONFIG_FILE, run / WEIGHTS_FILE
    if not cfg.is_file() or not weights.is_file():
        raise ImitationError(
            f"{os.fspath(run)!r} holds no trained policy ({POLICY_CONFIG_FILE} and "
            f"{WEIGHTS_FILE}); train one with `haoi imitate --demos DEMOS --out RUN`"
        )
    meta = json.loads(cfg.read_text())
    if meta.get("format_version") != POLICY_FORMAT_VERSION:
        raise ImitationError(
            f"{os.fspath(cfg)!r} has policy format version {meta.get('format_version')!r}; this "
            f"haoi reads version {POLICY_FORMAT_VERSION}"
        )
    obs_mode = meta.setdefault("obs_mode", "state")  # files of before the modes: flat ones
    meta.setdefault("num_points", 0)
    if obs_mode not in OBS_MODES:
        raise ImitationError(
            f"{os.fspath(cfg)!r} has observation mode {obs_mode!r}; this haoi reads "
            f"{', '.join(map(repr, OBS_MODES))}"
        )
    space = observation_space(obs_mode, int(meta["obs_size"]), int(meta["num_points"]))
    policy = make_policy_for(
        space, meta["act_size"], tuple(meta["net_arch"]), meta["log_std_init"], 1e-3,
        point_net_arch=meta.get("point_net_arch", POINT_NET_ARCH),
    )  # fmt: skip
    policy.load_state_dict(load_file(os.fspath(weights)))
    policy.set_training_mode(False)
    return policy, meta
