"""Evaluator runs: checkpoints in the shared store (:mod:`policies.checkpoints`), and the
dataset an evaluator belongs to.

An evaluator's feature space is specific to the data it was trained on: a report on another
dataset (its ``manifest.json`` differs) or another schema version is refused unless asked for.
"""

from __future__ import annotations

import hashlib
import os

import torch

from policies.checkpoints import (
    CheckpointKind,
    load_state_strict,
    read_run_checkpoint,
    save_run_checkpoint,
)
from policies.evaluator.config import CONFIG_FILE, EvaluatorConfig
from policies.evaluator.errors import EvaluatorCheckpointError, EvaluatorInputError
from policies.evaluator.model import Evaluator

FORMAT = "haoi-evaluator"
FORMAT_VERSION = 1
KIND = CheckpointKind(
    FORMAT, FORMAT_VERSION, CONFIG_FILE, EvaluatorCheckpointError, "evaluator run"
)


def manifest_sha256(data_root: str | os.PathLike) -> str:
    """SHA-256 of a dataset's ``manifest.json``.

    Raises:
        EvaluatorInputError: the directory has no manifest.
    """
    path = os.path.join(os.fspath(data_root), "manifest.json")
    if not os.path.isfile(path):
        raise EvaluatorInputError(
            "data",
            f"{os.fspath(data_root)!r} has no manifest.json: not a HAOI-Lang dataset "
            "(build one with 'haoi data build')",
        )
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def save_evaluator(
    run_dir: str, model: Evaluator, step: int, optimizer_state=None, state=None
) -> str:
    """Writes a checkpoint of an evaluator run (atomic) and returns its directory."""
    return save_run_checkpoint(
        KIND, run_dir, model.config.to_json(), model.state_dict(), step, optimizer_state, state
    )


def load_evaluator(
    path: str | os.PathLike, device: str | torch.device = "cpu"
) -> tuple[Evaluator, dict]:
    """The trained evaluator of a run (or checkpoint) directory and its training state
    (``step``, ``path``, the JSON state, and ``optimizer_tensors``: the flat optimizer tensors).

    Raises:
        EvaluatorCheckpointError: missing, damaged or foreign.
    """
    raw = read_run_checkpoint(KIND, path)
    try:
        config = EvaluatorConfig.from_json(raw.config_text)
    except EvaluatorInputError as e:
        raise EvaluatorCheckpointError(raw.path, f"invalid {CONFIG_FILE} ({e})") from None
    model = Evaluator(config)
    load_state_strict(KIND, model, raw.model_state, raw.path)
    state = {"step": raw.step, **raw.state, "path": raw.path}
    state["optimizer_tensors"] = raw.optimizer_state
    return model.eval().to(device), state


def check_dataset(config: EvaluatorConfig, data_root: str, where: str) -> None:
    """Refuses a dataset other than the one the evaluator was trained on.

    Raises:
        EvaluatorCheckpointError: another manifest or schema version.
    """
    from haoi_envs.data.schema import SCHEMA_VERSION

    if config.schema_version != SCHEMA_VERSION:
        raise EvaluatorCheckpointError(
            where,
            f"trained on dataset schema {config.schema_version}, this code reads "
            f"{SCHEMA_VERSION}; retrain it with 'haoi train evaluator'",
        )
    sha = manifest_sha256(data_root)
    if config.dataset_manifest_sha256 != sha:
        raise EvaluatorCheckpointError(
            where,
            f"trained on another dataset than {data_root!r} (manifest SHA-256 "
            f"{config.dataset_manifest_sha256[:12]} vs {sha[:12]}): its feature space does not "
            "transfer; train one on this dataset or pass --allow-other-dataset",
        )
