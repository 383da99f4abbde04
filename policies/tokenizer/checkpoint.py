"""Tokenizer checkpoints: the shared run-checkpoint store (:mod:`policies.checkpoints`) with the
tokenizer's format tag, its ``tokenizer_config.json`` and its :class:`CheckpointError`.

A checkpoint is a directory ``step-XXXXXXXX/`` holding ``model.safetensors``,
``optimizer.safetensors`` (optional), ``tokenizer_config.json`` and ``checkpoint.json`` (format
tag, step, SHA-256 of each tensor file, free-form training state). It is written under a
temporary name and renamed into place; the run's ``latest.json`` then points at it (replaced
atomically), so an interrupted save never leaves a half-written checkpoint behind.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, fields

import torch

from policies.checkpoints import (
    CHECKPOINTS_DIR,
    LATEST_FILE,
    META_FILE,
    MODEL_FILE,
    OPTIMIZER_FILE,
    CheckpointKind,
    flatten_optimizer,
    load_state_strict,
    read_run_checkpoint,
    resolve_run_checkpoint,
    save_run_checkpoint,
    unflatten_optimizer,
)
from policies.tokenizer.config import CONFIG_FILE, LEGACY_DEFAULTS, TokenizerConfig
from policies.tokenizer.errors import CheckpointError, TokenizerInputError

FORMAT = "haoi-tokenizer"
FORMAT_VERSION = 1
KIND = CheckpointKind(FORMAT, FORMAT_VERSION, CONFIG_FILE, CheckpointError, "tokenizer run")
"""The tokenizer's checkpoint kind."""

__all__ = [
    "CHECKPOINTS_DIR",
    "FORMAT",
    "FORMAT_VERSION",
    "KIND",
    "LATEST_FILE",
    "META_FILE",
    "MODEL_FILE",
    "OPTIMIZER_FILE",
    "Checkpoint",
    "flatten_optimizer",
    "load_checkpoint",
    "load_model_state",
    "resolve_checkpoint",
    "save_checkpoint",
    "unflatten_optimizer",
]


@dataclass(frozen=True)
class Checkpoint:
    """A loaded checkpoint.

    Attributes:
        path: its directory.
        config: the tokenizer configuration.
        model_state: tensors of the model's state dict.
        optimizer_state: flat tensors of the optimizer state (empty if none was saved).
        step: training steps done.
        state: free-form JSON training state (history, train config ...).
    """

    path: str
    config: TokenizerConfig
    model_state: dict[str, torch.Tensor]
    optimizer_state: dict[str, torch.Tensor]
    step: int
    state: dict


def save_checkpoint(
    run_dir: str | os.PathLike,
    config: TokenizerConfig,
    model_state: dict[str, torch.Tensor],
    step: int,
    optimizer_state: dict[str, torch.Tensor] | None = None,
    state: dict | None = None,
    keep: int = 2,
) -> str:
    """Writes a checkpoint of a tokenizer run atomically (arguments as
    :func:`policies.checkpoints.save_run_checkpoint`, with the tokenizer's configuration);
    returns its directory."""
    return save_run_checkpoint(
        KIND, run_dir, config.to_json(), model_state, step, optimizer_state, state, keep
    )


def resolve_checkpoint(path: str | os.PathLike) -> str | None:
    """The checkpoint directory of a run directory (via ``latest.json``) or a checkpoint directory.

    Returns ``None`` for a run directory without checkpoints.

    Raises:
        CheckpointError: the path does not exist or ``latest.json`` is damaged.
    """
    return resolve_run_checkpoint(KIND, path)


def load_checkpoint(path: str | os.PathLike) -> Checkpoint:
    """Loads a checkpoint (a run directory's latest, or a checkpoint directory).

    Only JSON and safetensors are read: loading never runs code.

    Raises:
        CheckpointError: missing, foreign (wrong format tag or version), damaged (checksum or
            parse failure) or with an invalid configuration.
    """
    raw = read_run_checkpoint(KIND, path)
    text = raw.config_text
    try:
        config = TokenizerConfig.from_json(text)
    except TokenizerInputError as e:
        raise CheckpointError(raw.path, f"invalid {CONFIG_FILE}: {e}") from None
    # A checkpoint's config names every field (to_json writes them all): one that lacks some was
    # written by older code whose defaults differ (e.g. before the rest frame), unless the
    # field's older value is known (LEGACY_DEFAULTS, filled in by from_dict).
    names = {fl.name for fl in fields(TokenizerConfig)} - set(LEGACY_DEFAULTS)
    missing = sorted(names - set(json.loads(text)))
    if missing:
        raise CheckpointError(
            raw.path, f"{CONFIG_FILE} lacks {missing}: written by an older haoi whose model "
            "differs; retrain (or add the fields with the values it was trained with)"
        )  # fmt: skip
    return Checkpoint(raw.path, config, raw.model_state, raw.optimizer_state, raw.step, raw.state)


def load_model_state(model: torch.nn.Module, state: dict[str, torch.Tensor], path: str) -> None:
    """Loads a state dict strictly, turning mismatches into :class:`CheckpointError`."""
    load_state_strict(KIND, model, state, path)
