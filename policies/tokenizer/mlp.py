"""The multilayer perceptron used by every encoder and decoder branch."""

from __future__ import annotations

from torch import nn


def mlp(
    in_dim: int,
    hidden: int,
    out_dim: int,
    layers: int,
    zero_last: bool = False,
    out_norm: bool = False,
) -> nn.Sequential:
    """Linear-SiLU stack ``in_dim -> hidden x layers -> out_dim``.

    Args:
        in_dim: input width.
        hidden: hidden width.
        out_dim: output width.
        layers: hidden layers (0: a single linear map).
        zero_last: initialise the last layer to zero (residual heads start at the identity).
        out_norm: end with a LayerNorm without affine parameters (fixed-scale latents).
    """
    mods: list[nn.Module] = []
    d = in_dim
    for _ in range(layers):
        mods += [nn.Linear(d, hidden), nn.LayerNorm(hidden), nn.SiLU()]
        d = hidden
    last = nn.Linear(d, out_dim)
    if zero_last:
        nn.init.zeros_(last.weight)
        nn.init.zeros_(last.bias)
    mods.append(last)
    if out_norm:
        mods.append(nn.LayerNorm(out_dim, elementwise_affine=False))
    return nn.Sequential(*mods)
