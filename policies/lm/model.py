"""The small backbone: a decoder-only transformer over a continuous prefix and discrete ids.

Input of one prompt, in order (positions learned):

1. ``object_tokens`` tokens projected from the object's point features (a PointNet over its cloud
   at the sequence's first joint state: xyz, moved-part flag, graspable flag);
2. one joint token (axis, origin, type, start value and range of the moved joint, category);
3. one facts token (the instruction's parsed amount and form, :mod:`policies.lm.instruction`);
4. the sentence encoder's per-token states of the instruction, projected (padding masked);
5. the discrete ids (:mod:`policies.lm.prompts`), each embedded with its column (special, g, l,
   r, j), its keyframe index and its position counted from the prompt's ``<SG>``.

Prefix tokens carry a segment embedding and their index within the segment, so a batch's text
may be trimmed to its longest sentence without moving the discrete positions.

Attention is causal over the whole input. The head's logits are masked to the grammar
(:meth:`~policies.lm.vocab.Vocabulary.column_mask`) in training and in decoding alike, so the
likelihood is over the ids that may stand at each place.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from policies.lm.config import LMConfig
from policies.lm.errors import LMInputError
from policies.lm.instruction import FACTS_DIM
from policies.lm.vocab import IGNORE, PAD_ID, SPECIAL_TOKENS, Vocabulary

POINT_DIM = 5
"""Per-point input: xyz (m), moved-part flag, graspable flag."""
JOINT_DIM = 17
"""Joint token input: axis (3), origin (3, m), revolute flag, start / lo / hi (joint units), and
the category one-hot (7)."""
PREFIX_SEGMENTS = 4


@dataclass(frozen=True)
class Conditioning:
    """The continuous prefix inputs of B prompts.

    Attributes:
        points: (B, N, 5) the object's cloud at the first joint state: xyz (object frame, m),
            moved-part flag, graspable flag.
        joint: (B, 17) joint features (:data:`JOINT_DIM`).
        facts: (B, 15) the instruction's facts (:func:`~policies.lm.instruction.facts_vector`).
        text: (B, L_text, 384) the sentence encoder's per-token states.
        text_mask: (B, L_text) bool, real tokens.
    """

    points: torch.Tensor
    joint: torch.Tensor
    facts: torch.Tensor
    text: torch.Tensor
    text_mask: torch.Tensor

    def __len__(self) -> int:
        return int(self.points.shape[0])

    def to(self, device: torch.device | str) -> Conditioning:
        """The inputs on ``device``."""
        return Conditioning(*(getattr(self, k).to(device) for k in _COND_FIELDS))

    def take(self, rows: slice | torch.Tensor) -> Conditioning:
        """The prompts ``rows`` (a (M,) index, repeats allowed, or a slice)."""
        return Conditioning(*(getattr(self, k)[rows] for k in _COND_FIELDS))


_COND_FIELDS = ("points", "joint", "facts", "text", "text_mask")


@dataclass(frozen=True)
class LMOutput:
    """Logits at the positions that have a target.

    Attributes:
        logits: (N, V) grammar-masked logits (``-inf`` outside the allowed ids).
        targets: (N,) their target ids.
        rows: (N,) their grammar rows.
        batch: (N,) the example of each.
    """

    logits: torch.Tensor
    targets: torch.Tensor
    rows: torch.Tensor
    batch: torch.Tensor


@dataclass(frozen=True)
class LMLoss:
    """The objective's total and its terms (``nll``; the trainer adds ``temp``)."""

    total: torch.Tensor
    terms: dict[str, torch.Tensor]


class _Block(nn.Module):
    def __init__(self, d: int, heads: int, dropout: float):
        super().__init__()
        self.heads = heads
        self.ln1 = nn.LayerNorm(d)
        self.qkv = nn.Linear(d, 3 * d)
        self.proj = nn.Linear(d, d)
        self.ln2 = nn.LayerNorm(d)
        self.mlp = nn.Sequential(nn.Linear(d, 4 * d), nn.GELU(), nn.Linear(4 * d, d))
        self.drop = nn.Dropout(dropout)
        self.p = dropout

    def forward(
        self,
        x: torch.Tensor,
        mask: torch.Tensor,
        cache: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> tuple[torch.Tensor, tuple[torch.Tensor, torch.Tensor]]:
        """x (B, L, d); mask (B, 1, L, L_cache + L) bool (True: attend); returns x and (k, v)."""
        B, L, d = x.shape
        h = self.heads
        q, k, v = self.qkv(self.ln1(x)).view(B, L, 3, h, d // h).permute(2, 0, 3, 1, 4)
        if cache is not None:
            k = torch.cat([cache[0], k], 2)
            v = torch.cat([cache[1], v], 2)
        a = F.scaled_dot_product_attention(
            q, k, v, attn_mask=mask, dropout_p=self.p if self.training else 0.0
        )
        x = x + self.drop(self.proj(a.transpose(1, 2).reshape(B, L, d)))
        x = x + self.drop(self.mlp(self.ln2(x)))
        return x, (k, v)


class ManipulationLM(nn.Module):
    """The manipulation language model (small backbone).

    Args:
        config: the :class:`~policies.lm.config.LMConfig`.
    """

    grammar: torch.Tensor

    def __init__(self, config: LMConfig, own_backbone: bool = True):
        super().__init__()
        c = self.config = config
        self.vocab = Vocabulary(config.token_names, config.codebook_size)
        d = c.d_model
        self.point_net = nn.Sequential(
            nn.Linear(POINT_DIM, 64),
            nn.GELU(),
            nn.Linear(64, 128),
            nn.GELU(),
            nn.Linear(128, 256),
        )
        self.object_proj = nn.Linear(256, c.object_tokens * d)
        self.joint_proj = nn.Sequential(nn.Linear(JOINT_DIM, d), nn.GELU(), nn.Linear(d, d))
        self.facts_proj = nn.Sequential(nn.Linear(FACTS_DIM, d), nn.GELU(), nn.Linear(d, d))
        self.text_proj = nn.Linear(c.text_dim, d)
        self.segment = nn.Embedding(PREFIX_SEGMENTS, d)
        if own_backbone:
            self.tok_emb = nn.Embedding(self.vocab.size, d)
        self.col_emb = nn.Embedding(self.vocab.columns + 1, d)
        self.frame_emb = nn.Embedding(c.max_frames + 1, d)
        self.prefix_pos = nn.Embedding(max(c.max_text_tokens, c.object_tokens), d)
        self.register_buffer("grammar", self.vocab.column_mask(), persistent=False)
        if own_backbone:  # the small backbone; the Hugging Face one brings its own
            self.pos_emb = nn.Embedding(c.max_prompt_tokens + c.max_output_tokens, d)
            self.blocks = nn.ModuleList(
                [_Block(d, c.num_heads, c.dropout) for _ in range(c.num_layers)]
            )
            self.ln_f = nn.LayerNorm(d)
            self.head = nn.Linear(d, self.vocab.size)
        self.apply(self._init)

    @staticmethod
    def _init(m: nn.Module) -> None:
        if isinstance(m, nn.Linear):
            nn.init.normal_(m.weight, std=0.02)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
        elif isinstance(m, nn.Embedding):
            nn.init.normal_(m.weight, std=0.02)

    @property
    def device(self) -> torch.device:
        """Where the weights are."""
        return self.text_proj.weight.device

    def logits(self, h: torch.Tensor) -> torch.Tensor:
        """(..., V) logits over the vocabulary from final hidden states (..., d)."""
        return self.head(h)

    # ------------------------------------------------------------------ embeddings
    def prefix(self, cond: Conditioning) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, L_prefix, d) prefix embeddings and (B, L_prefix) bool validity.

        The text may be narrower than ``max_text_tokens`` (a batch's states trimmed to its
        longest sentence): each prefix token's position is its index within its segment.
        """
        c = self.config
        B = len(cond)
        if cond.text.shape[1] > c.max_text_tokens or cond.text.shape[2] != c.text_dim:
            raise LMInputError(
                "text",
                f"expected (B, <= {c.max_text_tokens}, {c.text_dim}), got {tuple(cond.text.shape)}",
            )
        pts = self.point_net(cond.points).amax(1)
        obj = self.object_proj(pts).view(B, c.object_tokens, -1)
        parts = [
            obj,
            self.joint_proj(cond.joint)[:, None],
            self.facts_proj(cond.facts)[:, None],
            self.text_proj(cond.text),
        ]
        dev = obj.device
        seg = torch.cat(
            [
                torch.full((p.shape[1],), k, device=dev, dtype=torch.long)
                for k, p in enumerate(parts)
            ]
        )
        idx = torch.cat([torch.arange(p.shape[1], device=dev) for p in parts])
        x = torch.cat(parts, 1) + self.segment(seg)[None] + self.prefix_pos(idx)[None]
        valid = torch.cat(
            [torch.ones(B, c.object_tokens + 2, dtype=torch.bool, device=dev), cond.text_mask], 1
        )
        return x, valid

    def columns_of(self, ids: torch.Tensor) -> torch.Tensor:
        """Column embedding index of ids: 0 for special ids, 1 + column for codebook ids."""
        ns = len(SPECIAL_TOKENS)
        col = (ids - ns).clamp(min=-1) // self.config.codebook_size + 1
        return torch.where(ids < ns, torch.zeros_like(ids), col)

    def embed_ids(self, ids: torch.Tensor, frames: torch.Tensor, start: int) -> torch.Tensor:
        """(B, L, d) embeddings of discrete ids at discrete positions ``start ..`` (counted
        from the prompt's ``<SG>``) with their keyframe indices."""
        L = ids.shape[1]
        pos = torch.arange(start, start + L, device=ids.device)
        return self.tok_emb(ids) + self.id_extras(ids, frames) + self.pos_emb(pos)[None]

    def id_extras(self, ids: torch.Tensor, frames: torch.Tensor) -> torch.Tensor:
        """(B, L, d) the column and keyframe embeddings added to each id's own."""
        fr = (frames + 1).clamp(0, self.config.max_frames)
        return self.col_emb(self.columns_of(ids)) + self.frame_emb(fr)

    def _run(
        self,
        x: torch.Tensor,
        key_valid: torch.Tensor,
        past: int = 0,
        cache: list | None = None,
    ) -> tuple[torch.Tensor, list]:
        """The blocks over x (B, L, d) at positions ``past ..``; key_valid (B, past + L)."""
        B, L, _ = x.shape
        q_pos = torch.arange(past, past + L, device=x.device)
        k_pos = torch.arange(past + L, device=x.device)
        mask = (k_pos[None, :] <= q_pos[:, None])[None] & key_valid[:, None, :]
        mask = mask[:, None]  # (B, 1, L, past + L)
        new = []
        for i, blk in enumerate(self.blocks):
            x, kv = blk(x, mask, None if cache is None else cache[i])
            new.append(kv)
        return self.ln_f(x), new

    # ------------------------------------------------------------------ training
    def forward(
        self,
        cond: Conditioning,
        ids: torch.Tensor,
        frames: torch.Tensor,
        targets: torch.Tensor,
        rows: torch.Tensor,
        token_count: int | None = None,
        weights: torch.Tensor | None = None,
    ) -> tuple[LMOutput, LMLoss]:
        """Teacher-forced logits and L_NLL of a batch.

        Args:
            cond: the prefix inputs of B prompts.
            ids: (B, L) input ids (right-padded with ``<PAD>``).
            frames: (B, L) keyframe index of each id.
            targets: (B, L) next ids (``IGNORE`` where there is no loss).
            rows: (B, L) grammar row of each target.
            token_count: divide the summed NLL by this (default: the batch's targets); with
                data parallelism every rank passes the global batch's count.
            weights: (B, L) weight of each target's NLL in ``total`` (default: 1 each;
                :attr:`~policies.lm.batches.Batch.weights`).

        Returns:
            :class:`LMOutput` at the target positions, and :class:`LMLoss`: ``total``, the
            weighted NLL summed and divided by ``token_count``; ``terms["nll"]``, the plain
            mean negative log-likelihood per target id, nats.
        """
        pre, valid = self.prefix(cond)
        Lp = pre.shape[1]
        x = torch.cat([pre, self.embed_ids(ids, frames, 0)], 1)
        key_valid = torch.cat([valid, ids != PAD_ID], 1)
        h, _ = self._run(x, key_valid)
        sel = targets != IGNORE
        b, t = sel.nonzero(as_tuple=True)
        logits = self.logits(h[b, Lp + t])
        logits = logits.masked_fill(~self.grammar[rows[b, t]], float("-inf"))
        tg = targets[b, t]
        n = token_count if token_count is not None else max(1, len(tg))
        ce = F.cross_entropy(logits, tg, reduction="none")
        nll = ce.sum() / n
        total = nll if weights is None else (ce * weights[b, t]).sum() / n
        return LMOutput(logits, tg, rows[b, t], b), LMLoss(total, {"nll": nll})

    # ------------------------------------------------------------------ decoding
    def step_logits(
        self,
        cond: Conditioning,
        ids: torch.Tensor,
        frames: torch.Tensor,
        cache: dict | None,
    ) -> tuple[torch.Tensor, dict]:
        """Logits of the next id after ``ids``; with a cache, only the new ids are run.

        Args:
            cond: the prefix inputs (B prompts).
            ids: (B, L) ids so far (all of them without a cache; the new ones with it).
            frames: (B, L) their keyframe indices.
            cache: ``None`` to run everything (and start a cache), or the cache returned by the
                previous call.

        Returns:
            ``(logits (B, V) unmasked, cache)``.
        """
        if cache is None:
            pre, valid = self.prefix(cond)
            x = torch.cat([pre, self.embed_ids(ids, frames, 0)], 1)
            kv_valid = torch.cat([valid, torch.ones_like(ids, dtype=torch.bool)], 1)
            h, kv = self._run(x, kv_valid)
            state = {"kv": kv, "valid": kv_valid, "len": x.shape[1], "ids": ids.shape[1]}
            return self.logits(h[:, -1]), state
        past = cache["len"]
        x = self.embed_ids(ids, frames, cache["ids"])
        kv_valid = torch.cat([cache["valid"], torch.ones_like(ids, dtype=torch.bool)], 1)
        h, kv = self._run(x, kv_valid, past, cache["kv"])
        state = {
            "kv": kv,
            "valid": kv_valid,
            "len": past + ids.shape[1],
            "ids": cache["ids"] + ids.shape[1],
        }
        return self.logits(h[:, -1]), state


def sample_next(
    logits: torch.Tensor,
    allowed: torch.Tensor,
    temperature: float,
    top_k: int,
    top_p: float,
    generator: torch.Generator | None,
) -> torch.Tensor:
    """Draws (B,) ids from (B, V) logits restricted to ``allowed`` (B, V) bool.

    ``temperature`` 0 takes the argmax; ``top_k`` > 0 keeps the k likeliest; ``top_p`` < 1 keeps
    the smallest set whose probability reaches it.
    """
    z = logits.float().masked_fill(~allowed, float("-inf"))
    if temperature <= 0:
        return z.argmax(-1)
    z = z / temperature
    if top_k > 0:
        kth = torch.topk(z, min(top_k, z.shape[-1]), -1).values[:, -1:]
        z = z.masked_fill(z < kth, float("-inf"))
    if top_p < 1.0:
        srt, order = torch.sort(z, -1, descending=True)
        cum = torch.softmax(srt, -1).cumsum(-1)
        drop = cum - torch.softmax(srt, -1) > top_p
        srt = srt.masked_fill(drop, float("-inf"))
        z = torch.full_like(z, float("-inf")).scatter(-1, order, srt)
    p = torch.softmax(z, -1)
    return torch.multinomial(p, 1, generator=generator).squeeze(-1)


def param_count(model: nn.Module) -> int:
    """Trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)


def check_sampling(temperature: float, top_k: int, top_p: float) -> None:
    """Raises :class:`LMInputError` for sampling settings out of range."""
    if not (
        isinstance(temperature, int | float) and math.isfinite(temperature) and temperature >= 0
    ):
        raise LMInputError("temperature", f"must be a finite number >= 0, got {temperature!r}")
    if isinstance(top_k, bool) or not isinstance(top_k, int) or top_k < 0:
        raise LMInputError("top_k", f"must be an integer >= 0 (0: off), got {top_k!r}")
    if not (isinstance(top_p, int | float) and 0 < top_p <= 1):
        raise LMInputError("top_p", f"must be in (0, 1], got {top_p!r}")
