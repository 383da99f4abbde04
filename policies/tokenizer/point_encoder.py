"""A small PointNet: shared per-point MLP, max pooling, projection to an object feature."""

from __future__ import annotations

import torch
from torch import nn

from policies.tokenizer.errors import TokenizerInputError

POINT_WIDTHS = (64, 128)
"""Widths of the shared per-point layers before the last one (of width F) and the pooling."""


class _MaxPool(torch.autograd.Function):
    """Max over dim 1 with a cheap backward: the gradient goes to the maximal entries.

    ``amax``'s own backward also divides by the number of ties (which floats practically never
    have) and ``max(dim)`` is slow forward on a middle dimension; this is ~1.3x faster than either
    for (M, 2048, F) point features.
    """

    @staticmethod
    def forward(ctx, x: torch.Tensor) -> torch.Tensor:
        out = x.amax(1)
        ctx.save_for_backward(x, out)
        return out

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        x, out = ctx.saved_tensors
        return (x == out[:, None]).to(grad.dtype) * grad[:, None]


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
        layers.append(nn.Linear(d, out_dim))
        self.point_mlp = nn.Sequential(*layers)
        self.head = nn.Sequential(nn.SiLU(), nn.Linear(out_dim, out_dim))

    def forward(self, points: torch.Tensor) -> torch.Tensor:
        """(M, N, 3) object-frame points (m) -> (M, F) features.

        Raises:
            TokenizerInputError: not (M, N, 3).
        """
        if points.ndim != 3 or points.shape[-1] != 3:
            raise TokenizerInputError("points", f"expected (M, N, 3), got {tuple(points.shape)}")
        # Objects are ~0.1-1 m across; x10 puts the coordinates near unit scale.
        return self.head(_MaxPool.apply(self.point_mlp(points * 10.0)))
