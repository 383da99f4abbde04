"""The evaluator: a text encoder and a motion encoder trained into one feature space.

Both encoders end in unit vectors times ``feature_scale`` (:class:`EvaluatorConfig`); matched
pairs are pulled together and mismatched ones apart by a symmetric InfoNCE loss on cosine
similarities, with pairs of the same instruction text never counted as negatives.

* text: the frozen sentence encoder's per-token states (all-MiniLM-L6-v2, 384-d), pooled by a
  learned query and by their mean, with the instruction's parsed numbers (amount, direction,
  side; :func:`policies.lm.instruction.facts_vector`), because pooled sentence embeddings carry
  amounts and sides weakly;
* motion: per keyframe the wrist, the fingers relative to it and the joint change
  (:meth:`MotionSet.motion_features`), a small transformer over the keyframes, mean-pooled, with
  the object's category.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from haoi_envs.constants import CATEGORIES
from policies.evaluator.config import EvaluatorConfig
from policies.evaluator.motions import MOTION_DIM
from policies.lm.instruction import FACTS_DIM

NUM_CATEGORIES = len(CATEGORIES)


class TextEncoder(nn.Module):
    """Instruction token states (B, L, text_dim) + facts (B, FACTS_DIM) -> (B, D) features."""

    def __init__(self, config: EvaluatorConfig):
        super().__init__()
        H = config.hidden_dim
        self.proj = nn.Linear(config.text_dim, H)
        self.query = nn.Parameter(torch.randn(1, 1, H) * 0.02)
        self.attn = nn.MultiheadAttention(H, config.num_heads, batch_first=True)
        self.facts = nn.Sequential(nn.Linear(FACTS_DIM, H), nn.GELU())
        self.head = nn.Sequential(
            nn.Linear(3 * H, H), nn.GELU(), nn.Dropout(config.dropout), nn.Linear(H, H)
        )
        self.out = nn.Linear(H, config.feature_dim)

    def forward(
        self, states: torch.Tensor, mask: torch.Tensor, facts: torch.Tensor
    ) -> torch.Tensor:
        """Unnormalised (B, D) text features.

        Args:
            states: (B, L, text_dim) token states (padding rows masked out).
            mask: (B, L) bool, True on real tokens.
            facts: (B, FACTS_DIM) parsed instruction numbers.
        """
        h = self.proj(states)
        q = self.query.expand(h.shape[0], -1, -1)
        pooled, _ = self.attn(q, h, h, key_padding_mask=~mask, need_weights=False)
        m = mask[..., None].to(h.dtype)
        mean = (h * m).sum(1) / m.sum(1).clamp(min=1.0)
        z = torch.cat([pooled[:, 0], mean, self.facts(facts)], -1)
        return self.out(self.head(z))


class MotionEncoder(nn.Module):
    """Motion features (B, K, MOTION_DIM) + category (B,) -> (B, D) features."""

    def __init__(self, config: EvaluatorConfig):
        super().__init__()
        H = config.hidden_dim
        self.inp = nn.Linear(MOTION_DIM, H)
        self.pos = nn.Parameter(torch.randn(1, config.max_frames, H) * 0.02)
        layer = nn.TransformerEncoderLayer(
            H, config.num_heads, 2 * H, config.dropout, activation="gelu", batch_first=True
        )
        self.body = nn.TransformerEncoder(layer, config.num_layers, enable_nested_tensor=False)
        self.category = nn.Embedding(NUM_CATEGORIES, H)
        self.head = nn.Sequential(nn.Linear(2 * H, H), nn.GELU(), nn.Linear(H, config.feature_dim))

    def forward(self, motion: torch.Tensor, category: torch.Tensor) -> torch.Tensor:
        """Unnormalised (B, D) motion features.

        Args:
            motion: (B, K, MOTION_DIM) per-keyframe features, K <= max_frames.
            category: (B,) int64 category indices.
        """
        K = motion.shape[1]
        h = self.body(self.inp(motion) + self.pos[:, :K])
        return self.head(torch.cat([h.mean(1), self.category(category)], -1))


class Evaluator(nn.Module):
    """Text and motion encoders sharing a D-dimensional feature space.

    Args:
        config: the architecture.
    """

    def __init__(self, config: EvaluatorConfig):
        super().__init__()
        self.config = config
        self.text = TextEncoder(config)
        self.motion = MotionEncoder(config)

    def _unit(self, z: torch.Tensor) -> torch.Tensor:
        return F.normalize(z, dim=-1) * self.config.feature_scale

    def encode_text(
        self, states: torch.Tensor, mask: torch.Tensor, facts: torch.Tensor
    ) -> torch.Tensor:
        """(B, D) text features on the sphere of radius ``feature_scale``."""
        return self._unit(self.text(states, mask, facts))

    def encode_motion(self, motion: torch.Tensor, category: torch.Tensor) -> torch.Tensor:
        """(B, D) motion features on the sphere of radius ``feature_scale``."""
        return self._unit(self.motion(motion, category))

    def forward(
        self,
        states: torch.Tensor,
        mask: torch.Tensor,
        facts: torch.Tensor,
        motion: torch.Tensor,
        category: torch.Tensor,
        same_text: torch.Tensor | None = None,
    ) -> tuple[tuple[torch.Tensor, torch.Tensor], torch.Tensor]:
        """Features of B matched pairs and their symmetric InfoNCE loss.

        Args:
            states, mask, facts: the texts (see :meth:`TextEncoder.forward`).
            motion, category: the motions (see :meth:`MotionEncoder.forward`).
            same_text: (B, B) bool, True where two pairs share their instruction text (those
                off-diagonal entries are not negatives); ``None``: all texts differ.

        Returns:
            ``((text (B, D), motion (B, D)), loss)``.
        """
        t = self.encode_text(states, mask, facts)
        m = self.encode_motion(motion, category)
        s = self.config.feature_scale
        logits = (t @ m.T) / (s * s * self.config.temperature)
        if same_text is not None:
            eye = torch.eye(len(t), dtype=torch.bool, device=t.device)
            logits = logits.masked_fill(same_text & ~eye, float("-inf"))
        target = torch.arange(len(t), device=t.device)
        loss = 0.5 * (F.cross_entropy(logits, target) + F.cross_entropy(logits.T, target))
        return (t, m), loss
