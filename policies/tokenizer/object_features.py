"""The object feature input of the tokenizer, cached per object outside training."""

from __future__ import annotations

import weakref

import torch
from torch import nn

from policies.tokenizer.frames import ObjectBank
from policies.tokenizer.pieces import Piece


class ObjectFeatureCache:
    """Point-encoder features of a bank's objects, kept while the encoder's weights are unchanged.

    Outside training (no gradient) the features are cached per bank object and recomputed
    whenever a point-encoder weight changes (an optimiser step or a loaded state bumps its
    version), or another bank or device is used.
    """

    def __init__(self) -> None:
        self._key: tuple | None = None
        self._bank: weakref.ref | None = None
        self._features: dict[int, torch.Tensor] = {}

    @property
    def features(self) -> dict[int, torch.Tensor]:
        """The cached (F,) features by bank object index."""
        return self._features

    def piece(
        self,
        encoder: nn.Module,
        object_index: torch.Tensor,
        objects: ObjectBank,
        device: torch.device,
        cache: bool,
    ) -> Piece:
        """The object feature input: (M, F) features of the distinct objects, (N,) which.

        Args:
            encoder: the point encoder.
            object_index: (N,) index into ``objects``.
            objects: the object bank.
            device: where the features are computed.
            cache: use and fill the cache (``False`` in training: features carry gradients).
        """
        uniq, inverse = torch.unique(object_index, return_inverse=True)
        ids = uniq.tolist()
        if not cache:
            return [(encoder(objects.clouds(ids).to(device)), inverse)]
        key = (str(device), tuple(p._version for p in encoder.parameters()))
        bank = self._bank() if self._bank is not None else None
        if self._key != key or bank is not objects:
            self._key, self._features = key, {}
            self._bank = weakref.ref(objects)
        missing = [i for i in ids if i not in self._features]
        if missing:
            feats = encoder(objects.clouds(missing).to(device))
            self._features.update(zip(missing, feats, strict=True))
        return [(torch.stack([self._features[i] for i in ids]), inverse)]
