"""A small PointNet: shared per-point MLP, max pooling, projection to an object feature."""

from __future__ import annotations

import torch
from torch import nn

from policies.tokenizer.errors import TokenizerInputError

POINT_WIDTHS = (64, 128)
"""Widths of the shared per-point layers before pooling."""


class PointEncoder(nn.Module):
    """Object point cloud -> global feature.

    Args:
        out_dim: feature width F.
    """

    def __init__(self, out_dim: int):
        super().__init__()
        layers: list[nn.Module] = []
        d = 3
        for w in POINT_WIDTHS:
            layers += [nn.Linear(d, w), nn.SiLU()]
            d = w
        layers.append(nn.Linear(d, 2 * out_dim))
        self.point_mlp = nn.Sequential(*layers)
        self.head = nn.Sequential(nn.SiLU(), nn.Linear(2 * out_dim, out_dim))

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        """(M, N, 3) object-frame points (m) -> (M, F) features.

        Raises:
            TokenizerInputError: not (M, N, 3).
        """
        if points.ndim != 3 or points.shape[-1] != 3:
            raise TokenizerInputError("points", f"expected (M, N, 3), got {tuple(points.shape)}")
        # Objects are ~0.1-1 m across; x10 puts the coordinates near unit scale.
        return self.head(self.point_mlp(points * 10.0).amax(1))
