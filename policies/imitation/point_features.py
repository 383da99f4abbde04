"""A features extractor for ``obs_mode="state+points"`` observations: the standardised state
beside a PointNet-style code of the object's labelled point cloud."""

from __future__ import annotations

from collections.abc import Sequence

import gymnasium as gym
import numpy as np
import torch
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor

from haoi_envs.errors import InvalidArgumentError
from policies.imitation.config import POINT_NET_ARCH


class StatePointsExtractor(BaseFeaturesExtractor):
    """``[standardised state, max over points of MLP(point, labels)]``.

    The state (B, D) is standardised as :class:`~policies.imitation.features.StandardizedFlatten`
    does (``(x - mean) / std``, clipped to +-10). Each point (B, P, 3), standardised per
    coordinate, joined with its labels (B, P, 2) ``[on the moved part, graspable]``, goes
    through one MLP shared by all points (ReLU after every layer) and the results are max-pooled
    over the points (PointNet), so the code does not depend on the points' order or count. The
    statistics are buffers (saved in the state dict, not trained), set from the demonstrations
    before training (:meth:`set_statistics`).

    Args:
        observation_space: the ``Dict`` of ``state`` (D,), ``points`` (P, 3) and
            ``point_labels`` (P, 2).
        point_net_arch: widths of the shared per-point MLP; the last is the code's size.

    Attributes:
        point_net_arch: those widths.
    """

    mean: torch.Tensor
    std: torch.Tensor
    point_mean: torch.Tensor
    point_std: torch.Tensor

    def __init__(
        self, observation_space: gym.spaces.Dict, point_net_arch: Sequence[int] = POINT_NET_ARCH
    ):
        state, labels = observation_space["state"].shape, observation_space["point_labels"].shape
        assert state is not None and labels is not None, "state and labels are Boxes"
        widths = [int(w) for w in point_net_arch]
        if not widths or min(widths) < 1:
            raise InvalidArgumentError(f"point_net_arch must be positive widths, got {widths}")
        self.point_net_arch = tuple(widths)
        d = int(np.prod(state))
        super().__init__(observation_space, features_dim=d + widths[-1])
        self.register_buffer("mean", torch.zeros(d))
        self.register_buffer("std", torch.ones(d))
        self.register_buffer("point_mean", torch.zeros(3))
        self.register_buffer("point_std", torch.ones(3))
        layers: list[torch.nn.Module] = []
        width = 3 + int(labels[-1])
        for w in widths:
            layers += [torch.nn.Linear(width, w), torch.nn.ReLU()]
            width = w
        self.point_mlp = torch.nn.Sequential(*layers)

    def set_statistics(self, observations: dict[str, np.ndarray]) -> None:
        """Sets the state's mean and std (D,) from ``state`` (N, D) and the points' (3,) from
        ``points`` (N, P, 3) (std floored at 1e-3)."""
        x = np.asarray(observations["state"], np.float64).reshape(len(observations["state"]), -1)
        self.mean.copy_(torch.as_tensor(x.mean(0), dtype=torch.float32))
        self.std.copy_(torch.as_tensor(np.maximum(x.std(0), 1e-3), dtype=torch.float32))
        p = np.asarray(observations["points"], np.float64).reshape(-1, 3)
        self.point_mean.copy_(torch.as_tensor(p.mean(0), dtype=torch.float32))
        self.point_std.copy_(torch.as_tensor(np.maximum(p.std(0), 1e-3), dtype=torch.float32))

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        """(B, D + code) features of a batch of dict observations."""
        state = observations["state"].flatten(1).float()
        state = ((state - self.mean) / self.std).clamp(-10.0, 10.0)
        points = ((observations["points"].float() - self.point_mean) / self.point_std).clamp(
            -10.0, 10.0
        )
        x = torch.cat([points, observations["point_labels"].float()], dim=-1)  # (B, P, 5)
        code = self.point_mlp(x).amax(dim=1)  # (B, widths[-1])
        return torch.cat([state, code], dim=1)
