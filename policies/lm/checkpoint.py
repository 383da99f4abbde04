"""Language-model runs: checkpoints (the shared store, :mod:`policies.checkpoints`) and the
frozen tokenizer they speak, copied into ``RUN/tokenizer/`` so a run loads on its own.

A run refuses a tokenizer whose columns, codebook size or ``model.safetensors`` checksum differ
from those its configuration records: its ids would mean other hands.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import dataclass

import torch

from policies.checkpoints import (
    MODEL_FILE,
    CheckpointKind,
    load_state_strict,
    read_run_checkpoint,
    resolve_run_checkpoint,
    save_run_checkpoint,
    sha256_of,
)
from policies.lm.config import CONFIG_FILE, LMConfig
from policies.lm.errors import LMCheckpointError, LMInputError

FORMAT = "haoi-lm"
FORMAT_VERSION = 1
KIND = CheckpointKind(FORMAT, FORMAT_VERSION, CONFIG_FILE, LMCheckpointError, "language-model run")
TOKENIZER_DIR = "tokenizer"
"""The run's copy of its tokenizer's checkpoint."""


@dataclass(frozen=True)
class LMCheckpoint:
    """A loaded language-model checkpoint.

    Attributes:
        path: its directory.
        run: the run directory (``path``'s run, or ``path`` itself for a bare checkpoint).
        config: the language model's configuration.
        model_state: the model's tensors.
        optimizer_state: flat optimizer tensors (empty if none).
        step: training steps done.
        state: JSON training state.
    """

    path: str
    run: str
    config: LMConfig
    model_state: dict[str, torch.Tensor]
    optimizer_state: dict[str, torch.Tensor]
    step: int
    state: dict


def tokenizer_checksum(tokenizer_path: str | os.PathLike) -> tuple[str, str]:
    """(checkpoint directory, SHA-256 of its ``model.safetensors``) of a tokenizer run.

    Raises:
        CheckpointError: not a tokenizer run (the tokenizer's error).
    """
    from policies.tokenizer.checkpoint import KIND as TOKENIZER_KIND

    ck = resolve_run_checkpoint(TOKENIZER_KIND, tokenizer_path)
    if ck is None:
        raise TOKENIZER_KIND.error(os.fspath(tokenizer_path), "no checkpoint: not a tokenizer run")
    return ck, sha256_of(os.path.join(ck, MODEL_FILE))


def check_tokenizer(config: LMConfig, tokenizer, sha: str, where: str) -> None:
    """Refuses a tokenizer that is not the one ``config`` was built on.

    Raises:
        LMCheckpointError: other columns, codebook size or checksum.
    """
    tc = tokenizer.config
    if (
        tuple(tc.token_names) != tuple(config.token_names)
        or int(tc.codebook_size) != config.codebook_size
    ):
        raise LMCheckpointError(
            where,
            f"built on a tokenizer with columns "
            f"{list(config.token_names)} of {config.codebook_size} entries; "
            f"this one has {list(tc.token_names)} of {tc.codebook_size}",
        )
    if config.tokenizer_sha256 and sha != config.tokenizer_sha256:
        raise LMCheckpointError(
            where,
            f"built on tokenizer weights {config.tokenizer_sha256[:12]}"
            f"..., got {sha[:12]}... (another tokenizer run); pass the one "
            "the run was trained with",
        )


def copy_tokenizer(run_dir: str, tokenizer_ck: str) -> str:
    """Copies a tokenizer checkpoint into ``run_dir/tokenizer`` (atomically); returns it."""
    dst = os.path.join(run_dir, TOKENIZER_DIR)
    if os.path.isdir(dst):
        return dst
    tmp = dst + f".tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    shutil.copytree(tokenizer_ck, tmp)
    os.replace(tmp, dst)
    return dst


def save_lm_checkpoint(
    run_dir: str,
    config: LMConfig,
    model_state: dict,
    step: int,
    optimizer_state: dict | None = None,
    state: dict | None = None,
) -> str:
    """Writes a checkpoint of a language-model run; returns its directory."""
    return save_run_checkpoint(
        KIND, run_dir, config.to_json(), model_state, step, optimizer_state, state
    )


def resolve_lm_checkpoint(path: str | os.PathLike) -> str | None:
    """The checkpoint directory of a run (``None`` without checkpoints)."""
    return resolve_run_checkpoint(KIND, path)


def load_lm_checkpoint(path: str | os.PathLike) -> LMCheckpoint:
    """Loads a language-model checkpoint (JSON and safetensors only: never runs code).

    Raises:
        LMCheckpointError: missing, foreign, damaged, or with an invalid configuration.
    """
    raw = read_run_checkpoint(KIND, path)
    try:
        config = LMConfig.from_json(raw.config_text)
    except LMInputError as e:
        raise LMCheckpointError(raw.path, f"invalid {CONFIG_FILE}: {e}") from None
    ck = os.path.normpath(raw.path)
    parent = os.path.dirname(os.path.dirname(ck))
    run = parent if os.path.isdir(os.path.join(parent, TOKENIZER_DIR)) else os.fspath(path)
    return LMCheckpoint(ck, run, config, raw.model_state, raw.optimizer_state, raw.step, raw.state)


def load_model_state(model: torch.nn.Module, state: dict, path: str) -> None:
    """Loads weights strictly, turning mismatches into :class:`LMCheckpointError`."""
    load_state_strict(KIND, model, state, path)
