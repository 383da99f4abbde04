"""Features of motion sets in the evaluator's space, in batches, with the texts encoded once."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import torch

from policies.evaluator.model import Evaluator
from policies.evaluator.motions import MotionSet

if TYPE_CHECKING:
    from policies.lm.text_encoder import SentenceEncoder

BATCH = 512
"""Motions or texts per evaluator call."""


def text_inputs(
    instructions: list[str], max_tokens: int, encoder=None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Frozen sentence-encoder states of instructions, padded.

    Args:
        instructions: N strings.
        max_tokens: word pieces kept per instruction.
        encoder: a :class:`policies.lm.text_encoder.SentenceEncoder` to reuse (its cache), or
            ``None`` for a new one.

    Returns:
        ``(states (N, L, 384) float16, mask (N, L) bool)``.
    """
    from policies.lm.text_encoder import SentenceEncoder

    enc = encoder or SentenceEncoder(max_tokens=max_tokens)
    uniq = list(dict.fromkeys(instructions))
    states, mask = enc.encode(uniq)
    pos = {s: i for i, s in enumerate(uniq)}
    idx = torch.as_tensor([pos[s] for s in instructions], dtype=torch.long)
    return states.to(torch.float16)[idx], mask[idx]


class FeatureExtractor:
    """Text and motion features of :class:`MotionSet`s under a frozen evaluator.

    Args:
        evaluator: the trained evaluator (put in eval mode).
        device: where it runs.
    """

    def __init__(self, evaluator: Evaluator, device: str | torch.device = "cpu"):
        self.evaluator = evaluator.eval().to(device)
        self.device = torch.device(device)
        self._encoder: SentenceEncoder | None = None

    @torch.no_grad()
    def text(self, motions: MotionSet) -> np.ndarray:
        """(N, D) features of the motions' instructions."""
        from policies.lm.text_encoder import SentenceEncoder

        cfg = self.evaluator.config
        if self._encoder is None:
            self._encoder = SentenceEncoder(max_tokens=cfg.max_text_tokens)
        states, mask = text_inputs(motions.instruction, cfg.max_text_tokens, self._encoder)
        facts = torch.from_numpy(np.asarray(motions.facts, np.float32))
        out = []
        for c in range(0, len(motions), BATCH):
            sl = slice(c, c + BATCH)
            out.append(
                self.evaluator.encode_text(
                    states[sl].float().to(self.device),
                    mask[sl].to(self.device),
                    facts[sl].to(self.device),
                ).cpu()
            )
        return torch.cat(out).numpy().astype(np.float64)

    @torch.no_grad()
    def motion(self, motions: MotionSet) -> np.ndarray:
        """(N, D) features of the motions."""
        x = torch.from_numpy(motions.motion_features())
        cat = torch.from_numpy(motions.category_index())
        out = []
        for c in range(0, len(motions), BATCH):
            sl = slice(c, c + BATCH)
            out.append(
                self.evaluator.encode_motion(x[sl].to(self.device), cat[sl].to(self.device)).cpu()
            )
        return torch.cat(out).numpy().astype(np.float64)
