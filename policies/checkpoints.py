"""Run checkpoints shared by every trained model of ``policies``: safetensors + JSON, atomic.

A run directory holds ``checkpoints/step-XXXXXXXX/`` directories and ``latest.json`` naming the
newest. A checkpoint directory holds ``model.safetensors``, ``optimizer.safetensors`` (optional),
the model's JSON configuration (its file name is the kind's) and ``checkpoint.json`` (format tag
and version, step, SHA-256 of each tensor file, free-form JSON training state). Each is written
under a temporary name and renamed into place, then ``latest.json`` is replaced atomically, so an
interrupted save never leaves a half-written checkpoint behind. A save killed outright (SIGKILL,
power loss) can leave its temporary ``checkpoints/.tmp-step-*`` directory: the next save removes
every one, the next load those older than :data:`STALE_TMP_SECONDS` (a younger one may be a
save in progress). Without ``latest.json`` (a save killed between the rename and its update, or
a deleted file) a run resolves to its newest ``step-*`` checkpoint whose files verify. Loading
reads only JSON and safetensors: it never runs code.

Each model names its :class:`CheckpointKind` (format tag, configuration file, error class); the
tokenizer's is in :mod:`policies.tokenizer.checkpoint`, the language model's in
:mod:`policies.lm.checkpoint`.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass

import torch
from safetensors import SafetensorError
from safetensors.torch import load_file, save_file

from haoi_envs.atomic import atomic_write_text, temporary_target
from haoi_envs.cli.outputs import apply_umask, make_dirs
from haoi_envs.errors import HaoiError

MODEL_FILE = "model.safetensors"
OPTIMIZER_FILE = "optimizer.safetensors"
META_FILE = "checkpoint.json"
LATEST_FILE = "latest.json"
CHECKPOINTS_DIR = "checkpoints"
STEP_PREFIX = "step-"
TMP_PREFIX = ".tmp-"
"""Temporary checkpoint directories (``.tmp-step-XXXXXXXX-<random>``) and files carry this."""
STALE_TMP_SECONDS = 3600.0
"""A load removes temporary checkpoint directories untouched for this long (a save's is
touched at each file it writes, seconds apart)."""


@dataclass(frozen=True)
class CheckpointKind:
    """What distinguishes one model's checkpoints from another's.

    Attributes:
        format: the format tag written into ``checkpoint.json`` (a foreign tag is refused).
        version: the format version this code reads and writes.
        config_file: the JSON configuration's file name inside a checkpoint.
        error: builds the error raised for an unusable checkpoint, from (path, reason).
        what: what the run is, for messages (e.g. ``"tokenizer run"``).
    """

    format: str
    version: int
    config_file: str
    error: Callable[[str, str], Exception]
    what: str


@dataclass(frozen=True)
class RawCheckpoint:
    """A verified checkpoint before its configuration is parsed.

    Attributes:
        path: its directory.
        config_text: the JSON configuration as written.
        model_state: tensors of the model's state dict.
        optimizer_state: flat optimizer tensors (empty if none was saved).
        step: training steps done.
        state: free-form JSON training state.
    """

    path: str
    config_text: str
    model_state: dict[str, torch.Tensor]
    optimizer_state: dict[str, torch.Tensor]
    step: int
    state: dict


def sha256_of(path: str | os.PathLike) -> str:
    """Hex SHA-256 of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    """Writes ``text`` to ``path`` through a temporary file and a rename
    (:func:`haoi_envs.atomic.atomic_write_text`)."""
    atomic_write_text(path, text)


def save_run_checkpoint(
    kind: CheckpointKind,
    run_dir: str | os.PathLike,
    config_json: str,
    model_state: dict[str, torch.Tensor],
    step: int,
    optimizer_state: dict[str, torch.Tensor] | None = None,
    state: dict | None = None,
    keep: int = 2,
) -> str:
    """Writes a checkpoint of a run atomically and points ``latest.json`` at it.

    Args:
        kind: the model's checkpoint kind.
        run_dir: the run directory.
        config_json: the model's configuration as JSON text (also copied to the run directory).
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
    make_dirs(root, f"checkpoint directory of {kind.what}")
    remove_stale_temporaries(run_dir)  # a run has one writer: every temporary left is stale
    name = f"{STEP_PREFIX}{int(step):08d}"
    tmp = tempfile.mkdtemp(prefix=f"{TMP_PREFIX}{name}-", dir=root)
    try:
        tensors = {k: v.detach().cpu().contiguous() for k, v in model_state.items()}
        save_file(tensors, os.path.join(tmp, MODEL_FILE), metadata={"format": kind.format})
        files = {MODEL_FILE: sha256_of(os.path.join(tmp, MODEL_FILE))}
        if optimizer_state:
            opt = {k: v.detach().cpu().contiguous() for k, v in optimizer_state.items()}
            save_file(opt, os.path.join(tmp, OPTIMIZER_FILE), metadata={"format": kind.format})
            files[OPTIMIZER_FILE] = sha256_of(os.path.join(tmp, OPTIMIZER_FILE))
        with open(os.path.join(tmp, kind.config_file), "w") as f:
            f.write(config_json)
        meta = {
            "format": kind.format,
            "format_version": kind.version,
            "step": int(step),
            "files": files,
            "state": state or {},
        }
        with open(os.path.join(tmp, META_FILE), "w") as f:
            json.dump(meta, f, indent=2)
        final = os.path.join(root, name)
        if os.path.exists(final):
            shutil.rmtree(final)
        # mkdtemp makes the folder 0700 and safetensors its files 0600: give them the modes a
        # plain mkdir/open would, so a checkpoint is as readable as the run's other files.
        for entry in os.listdir(tmp):
            apply_umask(os.path.join(tmp, entry))
        apply_umask(tmp, directory=True)
        os.replace(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    write_text_atomic(
        os.path.join(run_dir, LATEST_FILE),
        json.dumps({"checkpoint": f"{CHECKPOINTS_DIR}/{name}"}),
    )
    write_text_atomic(os.path.join(run_dir, kind.config_file), config_json)
    olds = [d for d in step_checkpoints(run_dir) if os.path.basename(d) != name]
    for d in olds[: max(0, len(olds) - (keep - 1))]:
        shutil.rmtree(d, ignore_errors=True)
    return final


def remove_stale_temporaries(run_dir: str | os.PathLike, older_than: float = 0.0) -> list[str]:
    """Removes temporary checkpoint directories (and ``latest.json`` temporaries) of a run.

    Args:
        run_dir: the run directory.
        older_than: only those last modified at least this many seconds ago (0: every one).

    Returns:
        The paths removed.
    """
    run_dir = os.fspath(run_dir)
    root = os.path.join(run_dir, CHECKPOINTS_DIR)
    found = []
    for folder, is_tmp in ((root, _is_tmp_checkpoint), (run_dir, _is_tmp_text)):
        try:
            names = os.listdir(folder)
        except OSError:
            continue
        found += [os.path.join(folder, n) for n in names if is_tmp(n)]
    now, removed = time.time(), []
    for p in found:
        try:
            if now - os.lstat(p).st_mtime < older_than:
                continue
            if os.path.isdir(p) and not os.path.islink(p):
                shutil.rmtree(p)
            else:
                os.remove(p)
        except OSError:  # gone meanwhile, or not ours to remove: leave it
            continue
        removed.append(p)
    return removed


def _is_tmp_checkpoint(name: str) -> bool:
    return name.startswith(f"{TMP_PREFIX}{STEP_PREFIX}")


def _is_tmp_text(name: str) -> bool:
    """A temporary of :func:`write_text_atomic` for a JSON file (``.latest.json.tmp-<pid>-<id>``;
    also the ``latest.json.tmp-<pid>`` of older versions)."""
    target = temporary_target(name)
    if target is not None:
        return target.endswith(".json")
    head, sep, pid = name.rpartition(TMP_PREFIX)
    return bool(sep) and head.endswith(".json") and pid.isdigit()


def step_checkpoints(run_dir: str | os.PathLike) -> list[str]:
    """The run's ``checkpoints/step-XXXXXXXX`` directories, oldest step first."""
    root = os.path.join(os.fspath(run_dir), CHECKPOINTS_DIR)
    try:
        names = os.listdir(root)
    except OSError:
        return []
    steps = []
    for n in names:
        digits = n[len(STEP_PREFIX) :]
        if n.startswith(STEP_PREFIX) and digits.isdigit() and os.path.isdir(os.path.join(root, n)):
            steps.append((int(digits), n))
    return [os.path.join(root, n) for _, n in sorted(steps)]


def _verify(kind: CheckpointKind, ck: str) -> tuple[dict, str]:
    """(checkpoint.json, the configuration text) of a checkpoint whose files verify.

    Raises:
        the kind's error: unreadable, foreign, or a file missing or with another SHA-256.
    """
    meta_path = os.path.join(ck, META_FILE)
    try:
        with open(meta_path) as f:
            meta = json.load(f)
    except (OSError, ValueError) as e:
        raise kind.error(meta_path, f"unreadable ({e})") from None
    if not isinstance(meta, dict) or meta.get("format") != kind.format:
        found = meta.get("format") if isinstance(meta, dict) else None
        raise kind.error(ck, f"format is {found!r}, expected {kind.format!r}")
    if meta.get("format_version") != kind.version:
        raise kind.error(
            ck, f"format version {meta.get('format_version')!r}, this code reads {kind.version}"
        )
    try:
        with open(os.path.join(ck, kind.config_file)) as f:
            text = f.read()
    except OSError as e:
        raise kind.error(ck, f"no readable {kind.config_file} ({e})") from None
    files = meta.get("files") or {}
    if not isinstance(files, dict) or MODEL_FILE not in files:
        raise kind.error(ck, f"{META_FILE} lists no {MODEL_FILE}")
    for name, digest in files.items():
        fp = os.path.join(ck, name)
        if not os.path.isfile(fp):
            raise kind.error(fp, "file is missing")
        if sha256_of(fp) != digest:
            raise kind.error(fp, "SHA-256 does not match checkpoint.json (damaged file)")
    return meta, text


def newest_intact_checkpoint(kind: CheckpointKind, run_dir: str | os.PathLike) -> str | None:
    """The run's newest ``checkpoints/step-*`` directory whose files verify, or ``None`` if it
    has none.

    Raises:
        the kind's error: the run has step directories but none verifies (the newest's reason).
    """
    cands = step_checkpoints(run_dir)
    first: Exception | None = None
    for ck in reversed(cands):
        try:
            _verify(kind, ck)
        except HaoiError as e:  # the kind's error
            first = first or e
            continue
        return ck
    if first is not None:
        raise kind.error(
            os.fspath(run_dir),
            f"no {LATEST_FILE}, and none of its {len(cands)} checkpoints verifies (the newest: "
            f"{first})",
        )
    return None


def resolve_run_checkpoint(kind: CheckpointKind, path: str | os.PathLike) -> str | None:
    """The checkpoint directory of a run directory or a checkpoint directory.

    A run directory resolves through ``latest.json``; without one, to its newest
    ``checkpoints/step-*`` whose files verify.

    Returns ``None`` for a run directory without checkpoints.

    Raises:
        the kind's error: the path does not exist, ``latest.json`` is damaged, or there is no
            ``latest.json`` and no checkpoint verifies.
    """
    return _resolve(kind, path)[0]


def _resolve(kind: CheckpointKind, path: str | os.PathLike) -> tuple[str | None, bool]:
    """(:func:`resolve_run_checkpoint`, whether it fell back for want of ``latest.json``)."""
    path = os.fspath(path)
    if os.path.isfile(os.path.join(path, META_FILE)):
        return path, False
    if not os.path.isdir(path):
        raise kind.error(path, "no such directory")
    latest = os.path.join(path, LATEST_FILE)
    if not os.path.isfile(latest):
        ck = newest_intact_checkpoint(kind, path)
        return ck, ck is not None
    try:
        with open(latest) as f:
            rel = json.load(f)["checkpoint"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise kind.error(latest, f"unreadable ({e})") from None
    return os.path.join(path, rel), False


def read_run_checkpoint(kind: CheckpointKind, path: str | os.PathLike) -> RawCheckpoint:
    """Reads and verifies a checkpoint (a run directory's latest, or a checkpoint directory).

    A run directory without ``latest.json`` gives its newest checkpoint whose files verify (a
    :class:`UserWarning` says which). Reading a run directory also removes its temporary
    checkpoint directories older than :data:`STALE_TMP_SECONDS` (left by a save that was
    killed).

    Raises:
        the kind's error: missing, foreign (another format tag or version) or damaged (checksum
            or parse failure).
    """
    path = os.fspath(path)
    ck, fell_back = _resolve(kind, path)
    if ck is None:
        raise kind.error(path, f"no {LATEST_FILE} and no {META_FILE}: not a {kind.what}")
    if fell_back:
        warnings.warn(
            f"{kind.what} {path!r} has no {LATEST_FILE}: using its newest intact checkpoint {ck!r}",
            stacklevel=2,
        )
    if os.path.normpath(ck) != os.path.normpath(path):
        remove_stale_temporaries(path, older_than=STALE_TMP_SECONDS)
    meta, text = _verify(kind, ck)
    tensors = {}
    for name in meta["files"]:
        fp = os.path.join(ck, name)
        try:
            tensors[name] = load_file(fp)
        except (SafetensorError, OSError, ValueError) as e:
            raise kind.error(fp, f"not a readable safetensors file ({e})") from None
    return RawCheckpoint(
        ck,
        text,
        tensors[MODEL_FILE],
        tensors.get(OPTIMIZER_FILE, {}),
        int(meta.get("step", 0)),
        dict(meta.get("state") or {}),
    )


def load_state_strict(
    kind: CheckpointKind, model: torch.nn.Module, state: dict[str, torch.Tensor], path: str
) -> None:
    """Loads a state dict strictly, turning mismatches into the kind's error."""
    own = model.state_dict()
    missing = sorted(set(own) - set(state))
    extra = sorted(set(state) - set(own))
    if missing or extra:
        raise kind.error(
            path, f"tensors do not match the model: missing {missing[:5]}, unexpected {extra[:5]}"
        )
    for k, v in state.items():
        if tuple(v.shape) != tuple(own[k].shape):
            raise kind.error(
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
