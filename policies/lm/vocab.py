"""The language model's discrete vocabulary: special tokens, then one id range per codebook.

Ids ``0 .. len(SPECIAL_TOKENS) - 1`` are the special tokens; then come the tokenizer's token
columns (``g, l, r, j`` for the paper's variant), each a range of ``codebook_size`` ids, so a
1024-entry tokenizer gives ``5 + 4 * 1024`` ids. The text is not spelt in these ids by the small
backbone: it reads the sentence encoder's per-token states as prefix embeddings (see
:mod:`policies.lm.text_encoder`); the Hugging Face backbone appends these ids after its own text
vocabulary (:mod:`policies.lm.hf_backbone`).

The grammar of an output (:meth:`Vocabulary.allowed`): ``<HO>`` opens it; then frames of one
token per column in order, each from its own range; ``<HO>`` closes it, and may only stand where a
frame would start, once at least ``min_frames`` frames are out; at ``max_frames`` it must.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from policies.lm.errors import LMInputError

PAD, SG, EG, HO, GAP = "<PAD>", "<SG>", "<EG>", "<HO>", "<GAP>"
SPECIAL_TOKENS: tuple[str, ...] = (PAD, SG, EG, HO, GAP)
"""``<PAD>`` pads batches; ``<SG>``/``<EG>`` bracket the given tokens of a prompt; ``<HO>`` opens
and closes the generated interaction; ``<GAP>`` marks where an interpolation's gap lies between
the known prefix and suffix."""
PAD_ID, SG_ID, EG_ID, HO_ID, GAP_ID = range(len(SPECIAL_TOKENS))
IGNORE = -100
"""Target id of positions without a loss."""


@dataclass(frozen=True)
class Vocabulary:
    """Special tokens and the codebook ranges of a tokenizer.

    Attributes:
        token_names: the tokenizer's token columns, e.g. ``("g", "l", "r", "j")``.
        codebook_size: entries per codebook (ids per column).
    """

    token_names: tuple[str, ...]
    codebook_size: int

    def __post_init__(self) -> None:
        if not self.token_names:
            raise LMInputError("token_names", "must name at least one tokenizer column")
        if self.codebook_size < 2:
            raise LMInputError("codebook_size", f"must be >= 2, got {self.codebook_size}")

    @classmethod
    def of_tokenizer(cls, config) -> Vocabulary:
        """The vocabulary of a :class:`~policies.tokenizer.TokenizerConfig`."""
        return cls(tuple(config.token_names), int(config.codebook_size))

    @property
    def columns(self) -> int:
        """Tokens per frame."""
        return len(self.token_names)

    @property
    def size(self) -> int:
        """Number of ids."""
        return len(SPECIAL_TOKENS) + self.columns * self.codebook_size

    def offset(self, column: int) -> int:
        """First id of a column's range."""
        return len(SPECIAL_TOKENS) + column * self.codebook_size

    def frames_to_ids(self, tokens: torch.Tensor) -> torch.Tensor:
        """(T, columns) codebook indices -> (T * columns,) ids, frame-major.

        Raises:
            LMInputError: wrong shape, or an index outside the codebook.
        """
        if tokens.ndim != 2 or tokens.shape[1] != self.columns:
            raise LMInputError(
                "tokens",
                f"expected (T, {self.columns}) for columns {list(self.token_names)}, "
                f"got {tuple(tokens.shape)}",
            )
        t = tokens.long()
        if t.numel() and (int(t.min()) < 0 or int(t.max()) >= self.codebook_size):
            raise LMInputError(
                "tokens",
                f"indices must lie in [0, {self.codebook_size}), got "
                f"[{int(t.min())}, {int(t.max())}]",
            )
        offs = torch.arange(self.columns) * self.codebook_size + len(SPECIAL_TOKENS)
        return (t + offs).reshape(-1)

    def ids_to_frames(self, ids: torch.Tensor) -> torch.Tensor:
        """(T * columns,) ids of whole frames -> (T, columns) codebook indices.

        Raises:
            LMInputError: a length that is not whole frames, or an id outside its column.
        """
        n = self.columns
        if ids.ndim != 1 or ids.numel() % n:
            raise LMInputError("ids", f"expected whole frames of {n} ids, got {tuple(ids.shape)}")
        t = ids.long().reshape(-1, n) - (torch.arange(n) * self.codebook_size + len(SPECIAL_TOKENS))
        if t.numel() and (int(t.min()) < 0 or int(t.max()) >= self.codebook_size):
            raise LMInputError("ids", "an id lies outside its column's codebook range")
        return t

    def column_mask(self) -> torch.Tensor:
        """(columns + 2, size) bool: row c allows column c's range; row ``columns`` allows
        column 0 or ``<HO>`` (a frame may start or the output close); row ``columns + 1`` allows
        ``<HO>`` only."""
        n, k = self.columns, self.codebook_size
        m = torch.zeros(n + 2, self.size, dtype=torch.bool)
        for c in range(n):
            m[c, self.offset(c) : self.offset(c) + k] = True
        m[n, self.offset(0) : self.offset(0) + k] = True
        m[n, HO_ID] = True
        m[n + 1, HO_ID] = True
        return m

    def allowed(self, position: int, min_frames: int, max_frames: int) -> int:
        """Row of :meth:`column_mask` for the output token at ``position`` (0: after ``<HO>``).

        Args:
            position: tokens already generated after the opening ``<HO>``.
            min_frames: frames before the closing ``<HO>`` may stand.
            max_frames: frames after which it must.
        """
        n = self.columns
        frames, col = divmod(position, n)
        if col:
            return col
        if frames >= max_frames:
            return n + 1
        return n if frames >= min_frames else 0
