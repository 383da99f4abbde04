"""Saving and loading imitation policies: ``RUN/model.zip`` (stable-baselines3 PPO) and
``RUN/policy.safetensors`` + ``RUN/policy.json`` (no unpickling)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.policies import ActorCriticPolicy

from haoi_envs.atomic import atomic_write
from policies.imitation.errors import ImitationError
from policies.imitation.features import StandardizedFlatten

WEIGHTS_FILE = "policy.safetensors"
POLICY_CONFIG_FILE = "policy.json"
MODEL_FILE = "model.zip"
POLICY_FORMAT_VERSION = 1


def policy_kwargs(net_arch: tuple[int, ...], log_std_init: float) -> dict:
    """The ``ActorCriticPolicy`` keyword arguments of every imitation policy."""
    return {
        "net_arch": {"pi": list(net_arch), "vf": list(net_arch)},
        "activation_fn": torch.nn.Tanh,
        "features_extractor_class": StandardizedFlatten,
        "log_std_init": float(log_std_init),
        "ortho_init": True,
    }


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


def _atomic_bytes(path: Path, write) -> None:
    atomic_write(path, write, suffix=path.suffix)


def save_policy(run: str | os.PathLike, policy: ActorCriticPolicy, meta: dict) -> None:
    """Writes ``policy.safetensors``, ``policy.json`` and ``model.zip`` (atomically each).

    Args:
        run: the run directory.
        policy: the trained policy.
        meta: JSON facts stored in ``policy.json`` (``net_arch``, ``log_std_init``,
            ``env_ids``, ``algo`` ...); the sizes are added here.
    """
    from safetensors.torch import save_file
    from stable_baselines3 import PPO

    run = Path(run)
    run.mkdir(parents=True, exist_ok=True)
    # The shared features extractor appears under three names: store a copy under each.
    state = {k: v.detach().cpu().clone().contiguous() for k, v in policy.state_dict().items()}
    _atomic_bytes(run / WEIGHTS_FILE, lambda p: save_file(state, p))
    info = dict(meta)
    obs_shape, act_shape = policy.observation_space.shape, policy.action_space.shape
    assert obs_shape is not None and act_shape is not None, "the policy's spaces are Boxes"
    info.update(
        format_version=POLICY_FORMAT_VERSION,
        obs_size=int(obs_shape[0]),
        act_size=int(act_shape[0]),
    )
    text = json.dumps(info, sort_keys=True, indent=1)
    _atomic_bytes(run / POLICY_CONFIG_FILE, lambda p: Path(p).write_text(text))

    class _Spaces(gym.Env):
        observation_space = policy.observation_space
        action_space = policy.action_space

    ppo = PPO(
        "MlpPolicy", _Spaces(), policy_kwargs=policy_kwargs(meta["net_arch"], meta["log_std_init"]),
        n_steps=64, batch_size=64, device="cpu", seed=0,
    )  # fmt: skip
    ppo.policy.load_state_dict(policy.state_dict())
    _atomic_bytes(run / MODEL_FILE, lambda p: ppo.save(p))


def load_policy(run: str | os.PathLike) -> tuple[ActorCriticPolicy, dict]:
    """Loads a policy from ``policy.safetensors`` + ``policy.json`` (no pickle).

    Returns:
        The policy (eval mode, CPU) and the JSON facts.

    Raises:
        ImitationError: no such files, or another policy format version.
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
    policy = make_policy(
        meta["obs_size"], meta["act_size"], tuple(meta["net_arch"]), meta["log_std_init"], 1e-3
    )
    policy.load_state_dict(load_file(os.fspath(weights)))
    policy.set_training_mode(False)
    return policy, meta
