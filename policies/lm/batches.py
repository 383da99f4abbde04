"""Training batches: prompts drawn from a corpus, teacher-forced, padded, with their prefix."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from policies.lm.config import LMConfig
from policies.lm.corpus import Corpus
from policies.lm.instruction import facts_vector, parse_instruction
from policies.lm.model import Conditioning
from policies.lm.prompts import NO_FRAME, eval_prompt, random_prompt, teacher_forced
from policies.lm.text_encoder import SentenceEncoder
from policies.lm.vocab import IGNORE, PAD_ID, Vocabulary


@dataclass(frozen=True)
class Batch:
    """B teacher-forced examples.

    Attributes:
        cond: their prefix inputs.
        ids: (B, L) input ids, ``<PAD>``-padded.
        frames: (B, L) keyframe index of each id.
        targets: (B, L) next ids (``IGNORE`` where there is no loss).
        rows: (B, L) grammar rows.
        sequences: (B,) corpus index of each example.
        output_frames: (B, M) keyframe index of each output frame (-1 past the output).
        weights: (B, L) float32 weight of each target's NLL (:attr:`Example.weights`; 0 where
            there is no target).
    """

    cond: Conditioning
    ids: torch.Tensor
    frames: torch.Tensor
    targets: torch.Tensor
    rows: torch.Tensor
    sequences: torch.Tensor
    output_frames: torch.Tensor
    weights: torch.Tensor

    @property
    def num_targets(self) -> int:
        """Ids with a loss."""
        return int((self.targets != IGNORE).sum())

    def to(self, device: torch.device | str) -> Batch:
        """The batch on ``device``."""
        return Batch(self.cond.to(device), *(getattr(self, k).to(device) for k in _ID_FIELDS))

    def take(self, rows: slice | torch.Tensor) -> Batch:
        """The examples ``rows`` (a data-parallel rank's share of the global batch)."""
        return Batch(self.cond.take(rows), *(getattr(self, k)[rows] for k in _ID_FIELDS))


_ID_FIELDS = ("ids", "frames", "targets", "rows", "sequences", "output_frames", "weights")


class BatchMaker:
    """Draws and collates examples of a corpus.

    Args:
        corpus: the tokenised split.
        config: the language model's configuration.
        encoder: the sentence encoder (its cache is filled on first use of each sentence).
    """

    def __init__(self, corpus: Corpus, config: LMConfig, encoder: SentenceEncoder):
        self.corpus = corpus
        self.config = config
        self.encoder = encoder
        self.vocab = Vocabulary(config.token_names, config.codebook_size)

    def warm(self) -> None:
        """Encodes every sentence of the corpus once (the encoder caches them)."""
        self.encoder.encode(
            sorted(set(self.corpus.instruction) | set(self.corpus.task_instruction))
        )

    def cond(self, seqs: np.ndarray, texts: list[str]) -> Conditioning:
        """The prefix inputs of corpus sequences ``seqs`` with the instructions ``texts``."""
        c, cfg = self.corpus, self.config
        facts = np.stack(
            [
                facts_vector(
                    parse_instruction(t), c.start[i], c.lo[i], c.hi[i], bool(c.revolute[i])
                )
                for i, t in zip(seqs, texts, strict=True)
            ]
        )
        text, mask = self.encoder.encode(texts)
        return Conditioning(
            torch.from_numpy(c.points[seqs].astype(np.float32)),
            torch.from_numpy(c.joint_feats[seqs].astype(np.float32)),
            torch.from_numpy(facts),
            text[:, : cfg.max_text_tokens],
            mask[:, : cfg.max_text_tokens],
        )

    def make(
        self,
        seqs: np.ndarray,
        rng: np.random.Generator | None,
        task: str | None = None,
    ) -> Batch:
        """A batch of the corpus sequences ``seqs``.

        Args:
            seqs: (B,) corpus indices.
            rng: draws the tasks, splits, corruption and instruction forms (training); ``None``
                takes ``task`` under the fixed evaluation split, no corruption, dataset
                instructions.
            task: the task when ``rng`` is ``None``.
        """
        cfg = self.config
        examples, texts, outs = [], [], []
        for i in seqs:
            tokens = self.corpus.sequence_tokens(int(i))
            if rng is None:
                prompt = eval_prompt(task or "generation", tokens, self.vocab, cfg)
                text = self.corpus.instruction[int(i)]
            else:
                prompt = random_prompt(tokens, self.vocab, cfg, rng)
                use_task = rng.random() < cfg.env_instruction_prob
                text = (
                    self.corpus.task_instruction[int(i)]
                    if use_task
                    else self.corpus.instruction[int(i)]
                )
            ex = teacher_forced(prompt, tokens, self.vocab, cfg, rng)
            examples.append(ex)
            texts.append(text)
            outs.append(
                np.arange(len(tokens))
                if prompt.output_frames is None
                else prompt.output_frames.numpy()
            )
        B = len(examples)
        L = max(len(e.ids) for e in examples)
        M = max(len(o) for o in outs)
        ids = torch.full((B, L), PAD_ID, dtype=torch.long)
        frames = torch.full((B, L), NO_FRAME, dtype=torch.long)
        targets = torch.full((B, L), IGNORE, dtype=torch.long)
        rows = torch.zeros((B, L), dtype=torch.long)
        weights = torch.zeros((B, L), dtype=torch.float32)
        out_frames = torch.full((B, M), -1, dtype=torch.long)
        for k, (e, o) in enumerate(zip(examples, outs, strict=True)):
            n = len(e.ids)
            ids[k, :n], frames[k, :n], targets[k, :n], rows[k, :n] = (
                e.ids,
                e.frames,
                e.targets,
                e.rows,
            )
            weights[k, :n] = e.weights
            out_frames[k, : len(o)] = torch.as_tensor(o)
        return Batch(
            self.cond(np.asarray(seqs), texts),
            ids,
            frames,
            targets,
            rows,
            torch.as_tensor(np.asarray(seqs)),
            out_frames,
            weights,
        )


def batch_sequences(step: int, n: int, batch_size: int, seed: int) -> np.ndarray:
    """Corpus indices of one training step: epoch-wise permutations seeded by (seed, epoch).

    A pure function of its arguments, so a resumed run (or every rank of a data-parallel run)
    sees exactly the batches it would have.
    """
    per_epoch = max(1, n // batch_size)
    epoch, k = divmod(step, per_epoch)
    perm = np.random.default_rng([seed, epoch]).permutation(n)
    return perm[k * batch_size : (k + 1) * batch_size]
