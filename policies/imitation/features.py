"""A features extractor that standardises observations with fixed statistics (from demos)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor


class StandardizedFlatten(BaseFeaturesExtractor):
    """Flattens the observation and standardises it: ``(obs - mean) / std``, clipped to +-10.

    ``mean`` and ``std`` (D,) are buffers (saved in the state dict, not trained); they start at
    0 and 1 and are set from the demonstrations before training (:meth:`set_statistics`).

    Args:
        observation_space: a flat Box of D values.
    """

    mean: torch.Tensor
    std: torch.Tensor

    def __init__(self, observation_space: gym.spaces.Box):
        d = int(np.prod(observation_space.shape))
        super().__init__(observation_space, features_dim=d)
        self.register_buffer("mean", torch.zeros(d))
        self.register_buffer("std", torch.ones(d))

    def set_statistics(self, observations: np.ndarray) -> None:
        """Sets mean and std from (N, D) observations (std floored at 1e-3)."""
        x = np.asarray(observations, np.float64).reshape(len(observations), -1)
        self.mean.copy_(torch.as_tensor(x.mean(0), dtype=torch.float32))
        self.std.copy_(torch.as_tensor(np.maximum(x.std(0), 1e-3), dtype=torch.float32))

    def forward(self, observations: torch.Tensor) -> torch.Tensor:
        x = observations.flatten(1).float()
        return ((x - self.mean) / self.std).clamp(-10.0, 10.0)
