"""Decoding constraints: rules on top of the grammar that narrow the ids a step may draw.

:func:`policies.lm.generate.generate` asks each constraint, at every output position, which
ids it allows (:meth:`DecodeConstraint.restrict`); the step draws from the grammar's ids that
every constraint allows. A row left with none keeps the grammar's ids (a constraint narrows the
choice, it never blocks a sequence). The constraints of the project:

- :class:`FirstIdMask`: fixed ids at the output's first id (the grasp side,
  :mod:`policies.lm.side_constraint`);
- :class:`~policies.lm.amount_constraint.JointAmount`: the <j> tokens kept on the way to the
  instructed joint value, and the output closed only once there;
- :class:`ColumnMask`: fixed ids in one column (:func:`known_grasp`: a completion's <g> among
  its context's);
- :class:`RowConstraints`: other rules for other rows of one batch (the instructions of many
  objects decoded together).
"""

from __future__ import annotations

import numpy as np
import torch


def every_entry(frame: torch.Tensor, column: int, size: int) -> torch.Tensor:
    """(size, columns) copies of ``frame`` (columns,) whose ``column`` runs over every entry
    of its codebook (what a rule decodes to learn what each entry would do)."""
    rows = frame.reshape(1, -1).repeat(size, 1).clone()
    rows[:, column] = torch.arange(size)
    return rows


def entry_mask(vocab, column: int, entries) -> torch.Tensor:
    """(V,) bool over the vocabulary: ``True`` at the ids of ``column``'s codebook ``entries``
    (int indices, or a (codebook,) bool array)."""
    e = torch.as_tensor(np.asarray(entries))
    if e.dtype == torch.bool:
        e = torch.nonzero(e).squeeze(1)
    mask = torch.zeros(vocab.size, dtype=torch.bool)
    mask[vocab.offset(column) + e.long()] = True
    return mask


class DecodeConstraint:
    """One rule of constrained decoding (subclasses override :meth:`restrict`)."""

    def restrict(
        self, position: int, output: torch.Tensor, allowed: torch.Tensor, logits: torch.Tensor
    ) -> torch.Tensor | None:
        """The ids this rule allows at ``position``.

        Args:
            position: output ids already drawn after the opening ``<HO>`` (0: the first).
            output: (B, position) int64 ids drawn so far (``PAD`` in rows that have ended).
            allowed: (B, V) bool, the grammar's ids (and earlier constraints') at this step.
            logits: (B, V) the model's logits at this step (a rule may read what the model
                would draw, e.g. whether it would close the output here).

        Returns:
            (B, V) or (V,) bool ids this rule allows, or ``None`` for no restriction here.
        """
        raise NotImplementedError


class FirstIdMask(DecodeConstraint):
    """Fixed ids at the output's first id.

    Args:
        mask: (V,) or (B, V) bool, the ids allowed at the first output position.
    """

    def __init__(self, mask: torch.Tensor):
        self.mask = mask

    def restrict(
        self, position: int, output: torch.Tensor, allowed: torch.Tensor, logits: torch.Tensor
    ) -> torch.Tensor | None:
        if position:
            return None
        return self.mask.to(allowed.device).reshape(-1, allowed.shape[1])


def apply_constraints(
    constraints, position: int, output: torch.Tensor, allowed: torch.Tensor, logits: torch.Tensor
) -> torch.Tensor:
    """(B, V) bool: ``allowed`` narrowed by each constraint in turn; a row a constraint would
    empty keeps what it had."""
    for c in constraints:
        r = c.restrict(position, output, allowed, logits)
        if r is None:
            continue
        both = allowed & r.to(allowed.device)
        allowed = torch.where(both.any(1, keepdim=True), both, allowed)
    return allowed


class ColumnMask(DecodeConstraint):
    """Fixed ids at every position of one column (e.g. the <g> entries a context already uses:
    :func:`known_grasp`).

    Args:
        column: the column (0: the first of each frame).
        columns: ids per frame.
        mask: (V,) or (B, V) bool, the ids allowed there.
    """

    def __init__(self, column: int, columns: int, mask: torch.Tensor):
        self.column, self.columns, self.mask = column, columns, mask

    def restrict(
        self, position: int, output: torch.Tensor, allowed: torch.Tensor, logits: torch.Tensor
    ) -> torch.Tensor | None:
        if position % self.columns != self.column:
            return None
        return self.mask.to(allowed.device).reshape(-1, allowed.shape[1])


class RowConstraints(DecodeConstraint):
    """Rules that hold for some rows of a batch only (rows outside every group are free).

    Args:
        groups: ``(rows, rule)`` pairs: (M,) int64 row indices and the rule they follow; the
            rule sees only its rows, always in this order (its state, if any, is per row).
    """

    def __init__(self, groups: list[tuple[torch.Tensor, DecodeConstraint]]):
        self.groups = [(torch.as_tensor(r, dtype=torch.long), c) for r, c in groups]

    def restrict(
        self, position: int, output: torch.Tensor, allowed: torch.Tensor, logits: torch.Tensor
    ) -> torch.Tensor | None:
        out = torch.ones_like(allowed, dtype=torch.bool)
        hit = False
        for rows, rule in self.groups:
            r = rows.to(allowed.device)
            got = rule.restrict(position, output[r], allowed[r], logits[r])
            if got is not None:
                out[r] = got.to(allowed.device).expand(len(r), -1)
                hit = True
        return out if hit else None


def known_grasp(vocab, tokens: torch.Tensor, known: torch.Tensor) -> ColumnMask | None:
    """The rule that keeps a completion's <g> among the entries its known frames use.

    A hand holding a moving part keeps one <g> while <j> follows the joint (the tokenizer's
    articulated frame), so the frames of a prediction or an interpolation gap rarely need a <g>
    their context does not hold. ``benchmarks/bench_lm.py`` prints the completions with the rule
    and without it.

    Args:
        vocab: the language model's vocabulary.
        tokens: (K, columns) the context's tokens.
        known: (M,) int64 indices of the known keyframes.

    Returns:
        The :class:`ColumnMask` of column ``g``, or ``None`` without a <g> column.
    """
    if "g" not in vocab.token_names:
        return None
    col = vocab.token_names.index("g")
    return ColumnMask(col, vocab.columns, entry_mask(vocab, col, tokens[known, col]))
