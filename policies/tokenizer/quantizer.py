"""One VQ-VAE codebook: nearest-entry quantisation, commitment loss, EMA updates, dead codes;
and residual quantisation through several codebooks in turn (:func:`quantize_residual`)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import NamedTuple

import torch
import torch.nn.functional as F
from torch import nn

from policies.tokenizer.errors import TokenizerInputError

DEAD_CODE_PULL = 0.1
"""A re-initialised entry is placed this fraction of the way from an encoder output toward the
output's nearest live entry: off the output (two resets from one output differ) but much
nearer to it than any other entry, so the new entry is used at once. (Random noise of 1% of
the latents' spread, as before, put entries off a low-dimensional latent set such as the 1-D
<j> curve of ``joint_axis_frame``, where they were never chosen and were reset again and
again: 132 of 1024 <j> entries in use after 1000 steps.)"""
EMA_EPS = 1e-5
"""Laplace smoothing of the EMA cluster sizes."""


@dataclass(frozen=True)
class Quantized:
    """The result of quantising a batch of latents.

    Attributes:
        quantized: (N, d) the chosen entries, with straight-through gradients to the input.
        indices: (N,) int64 entry indices.
        loss: scalar commitment loss ``||sg[z] - e||^2 + beta ||z - sg[e]||^2`` (only the beta
            term with EMA updates, whose codebook is not trained by gradients).
    """

    quantized: torch.Tensor
    indices: torch.Tensor
    loss: torch.Tensor


def _distances(z: torch.Tensor, table: torch.Tensor) -> torch.Tensor:
    """(N, K) squared Euclidean distances of (N, d) rows to the (K, d) ``table``, less ||z||^2.

    ||z||^2 is the same for every entry of a row, so it changes no ranking within a row.
    """
    return torch.addmm((table**2).sum(1)[None], z, table.T, beta=1.0, alpha=-2.0)


def _nearest_rows(z: torch.Tensor, table: torch.Tensor) -> torch.Tensor:
    """(N,) index of the row of ``table`` (K, d) nearest (squared Euclidean) each (N, d) row."""
    return _distances(z, table).argmin(1)


class VectorQuantizer(nn.Module):
    """A codebook of K entries of dimension d.

    Buffers ``usage`` (K,) track an exponential moving average of assignments per training
    step; entries with usage below ``dead_threshold`` are re-initialised from encoder outputs
    every ``dead_every`` steps (and at the first step, which initialises the codebook from data).

    Args:
        num_codes: K.
        dim: d.
        beta: commitment weight.
        ema: update entries by EMA of assigned latents instead of by gradients.
        decay: EMA decay.
        dead_threshold: usage below which an entry is dead (0: never reset).
        dead_every: steps between dead-code checks.
    """

    usage: torch.Tensor
    steps: torch.Tensor
    ema_count: torch.Tensor
    ema_sum: torch.Tensor
    round_hits: torch.Tensor

    def __init__(
        self,
        num_codes: int,
        dim: int,
        beta: float = 0.25,
        ema: bool = False,
        decay: float = 0.99,
        dead_threshold: float = 1e-3,
        dead_every: int = 100,
    ):
        super().__init__()
        self.num_codes, self.dim, self.beta = num_codes, dim, beta
        self.ema, self.decay = ema, decay
        self.dead_threshold, self.dead_every = dead_threshold, dead_every
        self.embedding = nn.Parameter(torch.randn(num_codes, dim) / dim**0.5, requires_grad=not ema)
        self.register_buffer("usage", torch.zeros(num_codes))
        self.register_buffer("steps", torch.zeros((), dtype=torch.int64))
        self.register_buffer("ema_count", torch.zeros(num_codes))
        self.register_buffer("ema_sum", self.embedding.detach().clone())
        hits = torch.zeros(num_codes, dtype=torch.bool)
        self.register_buffer("round_hits", hits, persistent=False)

    def nearest(self, z: torch.Tensor) -> torch.Tensor:
        """(N,) index of the nearest entry (squared Euclidean) of each (N, d) latent."""
        self._check_latent(z)
        return _nearest_rows(z.detach(), self.embedding.detach())

    def nearest_k(self, z: torch.Tensor, k: int) -> torch.Tensor:
        """(N, k) indices of the ``k`` entries nearest each (N, d) latent, nearest first.

        Raises:
            TokenizerInputError: a latent of the wrong shape, or ``k`` outside [1, K].
        """
        self._check_latent(z)
        if isinstance(k, bool) or not isinstance(k, int) or not 1 <= k <= self.num_codes:
            raise TokenizerInputError("k", f"must be an integer in [1, {self.num_codes}], got {k}")
        d = _distances(z.detach(), self.embedding.detach())
        return d.topk(k, dim=1, largest=False).indices

    def _check_latent(self, z: torch.Tensor) -> None:
        if z.ndim != 2 or z.shape[1] != self.dim:
            raise TokenizerInputError("latent", f"expected (N, {self.dim}), got {tuple(z.shape)}")

    def lookup(self, indices: torch.Tensor) -> torch.Tensor:
        """(..., d) entries of (...,) int indices.

        Raises:
            TokenizerInputError: non-integer indices or indices outside [0, K).
        """
        return F.embedding(self.check_indices(indices), self.embedding)

    def check_indices(self, indices: torch.Tensor) -> torch.Tensor:
        """The indices as int64, after checking them.

        Raises:
            TokenizerInputError: non-integer indices or indices outside [0, K).
        """
        if indices.dtype.is_floating_point or indices.dtype == torch.bool:
            raise TokenizerInputError("tokens", f"must be integers, got {indices.dtype}")
        if indices.numel() and (int(indices.min()) < 0 or int(indices.max()) >= self.num_codes):
            raise TokenizerInputError(
                "tokens",
                f"values must be in [0, {self.num_codes}), got [{int(indices.min())}, "
                f"{int(indices.max())}]",
            )
        return indices.long()

    def forward(self, z: torch.Tensor) -> Quantized:
        """Quantises (N, d) latents; in training mode also updates usage, EMA and dead codes."""
        if self.training:
            self._maybe_reset(z)
        idx = self.nearest(z)
        e = F.embedding(idx, self.embedding)
        commit = F.mse_loss(z, e.detach())
        if self.ema:
            loss = self.beta * commit
        else:
            loss = F.mse_loss(e, z.detach()) + self.beta * commit
        if self.training:
            self._update(z, idx)
        return Quantized(z + (e - z).detach(), idx, loss)

    @torch.no_grad()
    def training_coverage(self, reset: bool = True) -> float:
        """The paper's CUC over the training steps since the last reset: the fraction of
        entries assigned (hence updated) at least once; ``reset`` starts a new round."""
        cuc = float(self.round_hits.double().mean())
        if reset:
            self.round_hits.zero_()
        return cuc

    def _update(self, z: torch.Tensor, idx: torch.Tensor) -> None:
        counts = torch.bincount(idx, minlength=self.num_codes).to(self.usage.dtype)
        self.round_hits |= counts > 0
        self.usage.mul_(self.decay).add_(counts, alpha=1 - self.decay)
        self.steps.add_(1)
        if not self.ema:
            return
        sums = torch.zeros_like(self.ema_sum).index_add_(0, idx, z.detach().to(self.ema_sum.dtype))
        self.ema_count.mul_(self.decay).add_(counts, alpha=1 - self.decay)
        self.ema_sum.mul_(self.decay).add_(sums, alpha=1 - self.decay)
        n = self.ema_count.sum()
        size = (self.ema_count + EMA_EPS) / (n + self.num_codes * EMA_EPS) * n
        self.embedding.data.copy_(self.ema_sum / size[:, None])

    @torch.no_grad()
    def dead_codes(self) -> torch.Tensor:
        """(K,) bool, entries whose usage is below the threshold."""
        return self.usage < self.dead_threshold

    @torch.no_grad()
    def _maybe_reset(self, z: torch.Tensor) -> None:
        if self.dead_threshold <= 0 or z.shape[0] == 0:
            return
        if int(self.steps) % self.dead_every != 0:
            return
        is_dead = self.dead_codes()
        dead = is_dead.nonzero().flatten()
        if dead.numel() == 0:
            return
        zs = z.detach()
        n = dead.numel()
        if zs.shape[0] >= n:  # distinct outputs where the batch has enough
            pick = torch.randperm(zs.shape[0], device=z.device)[:n]
        else:
            pick = torch.randint(0, zs.shape[0], (n,), device=z.device)
        src = zs[pick]
        if not bool(is_dead.all()):
            table = self.embedding.detach()[~is_dead]
            new = src + DEAD_CODE_PULL * (table[_nearest_rows(src, table)] - src)
        else:  # the first step: every entry is dead
            new = src
        self.embedding.data[dead] = new.to(self.embedding.dtype)
        self.ema_sum[dead] = new.to(self.ema_sum.dtype)
        self.ema_count[dead] = 1.0
        # A fresh entry gets one step of credit so that it is not reset again at once.
        self.usage[dead] = max(self.dead_threshold, 1.0 - self.decay)

    def extra_repr(self) -> str:
        return f"K={self.num_codes}, d={self.dim}, ema={self.ema}, beta={self.beta}"


class ResidualQuantized(NamedTuple):
    """A latent quantised by codebooks in turn (:func:`quantize_residual`).

    Attributes:
        quantized: (N, d) the sum of the stages' entries, with straight-through gradients.
        indices: each stage's (N,) int64 entry indices, in stage order.
    """

    quantized: torch.Tensor
    indices: list[torch.Tensor]


def quantize_residual(
    stages: Sequence[tuple[str, VectorQuantizer]],
    z: torch.Tensor,
    losses: dict[str, torch.Tensor],
) -> ResidualQuantized:
    """Quantises (N, d) latents with the codebooks ``stages`` in turn, each stage quantising
    what the previous ones left (the residual, detached).

    Args:
        stages: (loss key, codebook) per stage; stages sharing a codebook share a key.
        z: (N, d) latents.
        losses: commitment losses by key, added to in place (a key's stages add up).

    Returns:
        The summed quantised latent and each stage's indices.
    """
    res, idx = z, []
    total: torch.Tensor | None = None
    for k, (key, book) in enumerate(stages):
        q = book(res)
        idx.append(q.indices)
        losses[key] = losses.get(key, 0.0) + q.loss
        total = q.quantized if total is None else total + q.quantized
        if k + 1 < len(stages):
            res = res - q.quantized.detach()
    assert total is not None, "quantised with no codebook"
    return ResidualQuantized(total, idx)
