"""The hierarchical VQ-VAE hand-object tokenizer <g, l, r, j> of SynHLMA.

* :class:`TokenizerConfig` (codebooks, token variant, loss weights; saved as JSON);
* :class:`TokenizerModel` (``forward(FrameBatch) -> (TokenizerOutput, TokenizerLoss)``);
* :class:`Tokenizer` (``encode(frames, object) -> (T, n_tokens)``, ``decode(tokens, object)``,
  ``load(run_dir)``);
* :func:`train_tokenizer` with :class:`TrainConfig` (``haoi train tokenizer``);
* :func:`evaluate` (MPJPE, vertex and J errors, penetration, codebook coverage and perplexity).
"""

from policies.tokenizer.checkpoint import load_checkpoint, save_checkpoint
from policies.tokenizer.config import VARIANTS, TokenizerConfig
from policies.tokenizer.errors import CheckpointError, TokenizerError, TokenizerInputError
from policies.tokenizer.frames import FrameBatch, FrameTable, ObjectBank, frames_from_sequence
from policies.tokenizer.metrics import codebook_stats, evaluate
from policies.tokenizer.model import TokenizerLoss, TokenizerModel, TokenizerOutput
from policies.tokenizer.quantizer import VectorQuantizer
from policies.tokenizer.tokenizer import DecodedFrames, Tokenizer
from policies.tokenizer.trainer import TrainConfig, TrainResult, train_tokenizer

__all__ = [
    "VARIANTS",
    "CheckpointError",
    "DecodedFrames",
    "FrameBatch",
    "FrameTable",
    "ObjectBank",
    "Tokenizer",
    "TokenizerConfig",
    "TokenizerError",
    "TokenizerInputError",
    "TokenizerLoss",
    "TokenizerModel",
    "TokenizerOutput",
    "TrainConfig",
    "TrainResult",
    "VectorQuantizer",
    "codebook_stats",
    "evaluate",
    "frames_from_sequence",
    "load_checkpoint",
    "save_checkpoint",
    "train_tokenizer",
]
