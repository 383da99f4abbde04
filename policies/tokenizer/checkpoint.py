"""Checkpoints: safetensors weights, optimizer and RNG state, JSON configs; atomic; no pickle.

A checkpoint is a directory ``step-XXXXXXXX/`` holding ``model.safetensors``,
``optimizer.safetensors`` (optional), ``tokenizer_config.json`` and ``checkpoint.json`` (format
tag, step, SHA-256 of each tensor file, free-form training state). It is written under a
temporary name and renamed into place; the run's ``latest.json`` then points at it (replaced
atomically), so an interrupted save never leaves a half-written checkpoint behind.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass, fields

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from policies.tokenizer.config import CONFIG_FILE, LEGACY_DEFAULTS, TokenizerConfig
from policies.tokenizer.errors import CheckpointError, TokenizerInputError

FORMAT = "haoi-tokenizer"
FORMAT_VERSION = 1
MODEL_FILE = "model.safetensors"
OPTIMIZER_FILE = "optimizer.safetensors"
META_FILE = "checkpoint.json"
LATEST_FILE = "latest.json"
CHECKPOINTS_DIR = "checkpoints"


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


def _sha256(path: str) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def save_checkpoint(
    run_dir: str | os.PathLike,
    config: TokenizerConfig,
    model_state: dict[str, torch.Tensor],
    step: int,
    optimizer_state: dict[str, torch.Tensor] | None = None,
    state: dict | None = None,
    keep: int = 2,
) -> str:
    """Writes a checkpoint of a run atomically and points ``latest.json`` at it.

    Args:
        run_dir: the run directory.
        config: the tokenizer configuration.
        model_state: the model's state dict (tensors).
        step: training steps done.
        optimizer_state: flat optimizer tensors (see :func:`flatten_optimizer`).
        state: JSON-serialisable training state.
        keep: checkpoints kept (older ones are deleted).

    Returns:
        The checkpoint directory.
    """
    run_dir = os.fspath(run_dir)
    root = os.path.join(run_dir, CHECKPOINTS_DIR)
    os.makedirs(root, exist_ok=True)
    name = f"step-{int(step):08d}"
    tmp = tempfile.mkdtemp(prefix=f".tmp-{name}-", dir=root)
    try:
        tensors = {k: v.detach().cpu().contiguous() for k, v in model_state.items()}
        save_file(tensors, os.path.join(tmp, MODEL_FILE), metadata={"format": FORMAT})
        files = {MODEL_FILE: _sha256(os.path.join(tmp, MODEL_FILE))}
        if optimizer_state:
            opt = {k: v.detach().cpu().contiguous() for k, v in optimizer_state.items()}
            save_file(opt, os.path.join(tmp, OPTIMIZER_FILE), metadata={"format": FORMAT})
            files[OPTIMIZER_FILE] = _sha256(os.path.join(tmp, OPTIMIZER_FILE))
        with open(os.path.join(tmp, CONFIG_FILE), "w") as f:
            f.write(config.to_json())
        meta = {"format": FORMAT, "format_version": FORMAT_VERSION, "step": int(step),
                "files": files, "state": state or {}}  # fmt: skip
        with open(os.path.join(tmp, META_FILE), "w") as f:
            json.dump(meta, f, indent=2)
        final = os.path.join(root, name)
        if os.path.exists(final):
            shutil.rmtree(final)
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    _write_json_atomic(
        os.path.join(run_dir, LATEST_FILE), {"checkpoint": f"{CHECKPOINTS_DIR}/{name}"}
    )
    with open(os.path.join(run_dir, CONFIG_FILE + ".tmp"), "w") as f:
        f.write(config.to_json())
    os.replace(os.path.join(run_dir, CONFIG_FILE + ".tmp"), os.path.join(run_dir, CONFIG_FILE))
    olds = sorted(d for d in os.listdir(root) if d.startswith("step-") and d != name)
    for d in olds[: max(0, len(olds) - (keep - 1))]:
        shutil.rmtree(os.path.join(root, d), ignore_errors=True)
    return final


def _write_json_atomic(path: str, obj: dict) -> None:
    tmp = f"{path}.tmp-{os.getpid()}"
    with open(tmp, "w") as f:
        json.dump(obj, f)
    os.replace(tmp, path)


def resolve_checkpoint(path: str | os.PathLike) -> str | None:
    """The checkpoint directory of a run directory (via ``latest.json``) or a checkpoint directory.

    Returns ``None`` for a run directory without checkpoints.

    Raises:
        CheckpointError: the path does not exist or ``latest.json`` is damaged.
    """
    path = os.fspath(path)
    if os.path.isfile(os.path.join(path, META_FILE)):
        return path
    if not os.path.isdir(path):
        raise CheckpointError(path, "no such directory")
    latest = os.path.join(path, LATEST_FILE)
    if not os.path.isfile(latest):
        return None
    try:
        with open(latest) as f:
            rel = json.load(f)["checkpoint"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise CheckpointError(latest, f"unreadable ({e})") from None
    return os.path.join(path, rel)


def load_checkpoint(path: str | os.PathLike) -> Checkpoint:
    """Loads a checkpoint (a run directory's latest, or a checkpoint directory).

    Only JSON and safetensors are read: loading never runs code.

    Raises:
        CheckpointError: missing, foreign (wrong format tag or version), damaged (checksum or
            parse failure) or with an invalid configuration.
    """
    path = os.fspath(path)
    ck = resolve_checkpoint(path)
    if ck is None:
        raise CheckpointError(path, f"no {LATEST_FILE} and no {META_FILE}: not a tokenizer run")
    meta_path = os.path.join(ck, META_FILE)
    try:
        with open(meta_path) as f:
            meta = json.load(f)
    except (OSError, ValueError) as e:
        raise CheckpointError(meta_path, f"unreadable ({e})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT:
        found = meta.get("format") if isinstance(meta, dict) else None
        raise CheckpointError(ck, f"format is {found!r}, expected {FORMAT!r}")
    if meta.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(
            ck, f"format version {meta.get('format_version')!r}, this code reads {FORMAT_VERSION}"
        )
    try:
        with open(os.path.join(ck, CONFIG_FILE)) as f:
            text = f.read()
        config = TokenizerConfig.from_json(text)
        # A checkpoint's config names every field (to_json writes them all): one that lacks
        # some was written by older code whose defaults differ (e.g. before the rest frame),
        # unless the field's older value is known (LEGACY_DEFAULTS, filled in by from_dict).
        names = {fl.name for fl in fields(TokenizerConfig)} - set(LEGACY_DEFAULTS)
        missing = sorted(names - set(json.loads(text)))
        if missing:
            raise CheckpointError(
                ck, f"{CONFIG_FILE} lacks {missing}: written by an older haoi whose model "
                "differs; retrain (or add the fields with the values it was trained with)"
            )  # fmt: skip
    except OSError as e:
        raise CheckpointError(ck, f"no readable {CONFIG_FILE} ({e})") from None
    except TokenizerInputError as e:
        raise CheckpointError(ck, f"invalid {CONFIG_FILE}: {e}") from None
    files = meta.get("files") or {}
    if MODEL_FILE not in files:
        raise CheckpointError(ck, f"{META_FILE} lists no {MODEL_FILE}")
    tensors = {}
    for name, digest in files.items():
        fp = os.path.join(ck, name)
        if not os.path.isfile(fp):
            raise CheckpointError(fp, "file is missing")
        if _sha256(fp) != digest:
            raise CheckpointError(fp, "SHA-256 does not match checkpoint.json (damaged file)")
        try:
            tensors[name] = load_file(fp)
        except (SafetensorError, OSError, ValueError) as e:
            raise CheckpointError(fp, f"not a readable safetensors file ({e})") from None
    return Checkpoint(ck, config, tensors[MODEL_FILE], tensors.get(OPTIMIZER_FILE, {}),
                      int(meta.get("step", 0)), dict(meta.get("state") or {}))  # fmt: skip


def load_model_state(model: torch.nn.Module, state: dict[str, torch.Tensor], path: str) -> None:
    """Loads a state dict strictly, turning mismatches into :class:`CheckpointError`."""
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    extra = sorted(set(state) - set(own))
    if missing or extra:
        raise CheckpointError(path, f"tensors do not match the model: missing {missing[:5]}, "
                              f"unexpected {extra[:5]}")  # fmt: skip
    for k, v in state.items():
        if tuple(v.shape) != tuple(own[k].shape):
            raise CheckpointError(
                path, f"tensor {k!r} has shape {tuple(v.shape)}, expected {tuple(own[k].shape)}"
            )
    model.load_state_dict(state)


def flatten_optimizer(opt: torch.optim.Optimizer) -> tuple[dict[str, torch.Tensor], dict]:
    """An optimizer's state as flat tensors plus a JSON part (param groups)."""
    sd = opt.state_dict()
    tensors = {}
    for pid, st in sd["state"].items():
        for k, v in st.items():
            tensors[f"state.{pid}.{k}"] = v if isinstance(v, torch.Tensor) else torch.tensor(v)
    return tensors, {"param_groups": sd["param_groups"]}


def unflatten_optimizer(
    opt: torch.optim.Optimizer, tensors: dict[str, torch.Tensor], groups: dict
) -> None:
    """Restores :func:`flatten_optimizer` output into ``opt``."""
    state: dict[int, dict] = {}
    for name, v in tensors.items():
        _, pid, k = name.split(".", 2)
        state.setdefault(int(pid), {})[k] = v
    opt.load_state_dict({"state": state, "param_groups": groups["param_groups"]})
