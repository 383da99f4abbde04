"""Training the tokenizer: batches of frames, Adam, validation, logs, checkpoints, resume."""

from __future__ import annotations

import json
import math
import os
import shlex
import shutil
import time
from dataclasses import asdict, dataclass, fields
from typing import cast

import torch

from haoi_envs.cli.outputs import make_dirs
from haoi_envs.data import HaoiLangDataset
from haoi_envs.errors import RunInterruptedError, check_choice
from policies.tokenizer.checkpoint import (
    flatten_optimizer,
    load_checkpoint,
    load_model_state,
    resolve_checkpoint,
    save_checkpoint,
    unflatten_optimizer,
)
from policies.tokenizer.config import TokenizerConfig
from policies.tokenizer.errors import CheckpointError, TokenizerInputError
from policies.tokenizer.frames import FrameTable
from policies.tokenizer.metrics import evaluate
from policies.tokenizer.model import build_model
from policies.tokenizer.quantizer import VectorQuantizer
from policies.tokenizer.scalar_log import ScalarLog

DEVICES = ("auto", "cpu", "cuda")
LR_SCHEDULES = ("constant", "cosine")
MIN_LR_FACTOR = 0.05
"""The cosine schedule decays to this fraction of ``lr``."""
TRAIN_CONFIG_FILE = "train_config.json"
RNG_KEY = "rng.torch"


@dataclass(frozen=True)
class TrainConfig:
    """Arguments of one training run.

    The paper trains with lr 2e-5 at batch 128; the default here is lr 1e-3, which the short CPU
    runs need (2e-5 is far too slow for a few thousand steps). Pass ``lr=2e-5`` for the paper's.

    Attributes:
        data: HAOI-Lang dataset directory.
        out: run directory (checkpoints, logs, curves).
        steps: total optimisation steps.
        batch_size: frames per step.
        lr: Adam learning rate.
        val_every: steps between validations (on the dataset's ``val`` split, held-out
            instances) and checkpoints; the last step always validates and checkpoints.
        val_frames: at most this many validation frames (evenly spaced).
        volume_frames: validation frames on which the (slow) penetration volume is estimated
            (0: not measured).
        seed: seed of the initialisation, the batch order and the dead-code resets.
        device: ``"auto"`` (CUDA when present), ``"cpu"`` or ``"cuda"``.
        categories: categories to train on (``None``: all in the dataset).
        grad_clip: gradient norm clip (0: none).
        frames_per_object: each batch holds ``batch_size // frames_per_object`` objects (drawn
            in proportion to their frames) with this many random frames each, so the point
            encoder and the penetration loss run on few objects per step (0: frames drawn
            uniformly, each epoch a permutation). At most ``batch_size`` is used.
        lr_schedule: ``"cosine"`` (linear warm-up, then cosine decay to 5% of ``lr`` at
            ``steps``) or ``"constant"``. The rate is a function of (step, steps): resuming
            with a larger ``steps`` continues on the stretched schedule.
        warmup_steps: linear warm-up steps of the cosine schedule.
        progress: show a progress bar.
        resume: continue from the run's latest checkpoint if there is one.
    """

    data: str
    out: str
    steps: int = 2000
    batch_size: int = 128
    lr: float = 1e-3
    val_every: int = 250
    val_frames: int = 2048
    volume_frames: int = 16
    seed: int = 0
    device: str = "auto"
    categories: tuple[str, ...] | None = None
    grad_clip: float = 1.0
    frames_per_object: int = 16
    lr_schedule: str = "cosine"
    warmup_steps: int = 100
    progress: bool = True
    resume: bool = True

    def __post_init__(self) -> None:
        object.__setattr__(self, "data", os.fspath(self.data))
        object.__setattr__(self, "out", os.fspath(self.out))
        if self.categories is not None:
            object.__setattr__(self, "categories", tuple(self.categories))
        for name in ("steps", "batch_size", "val_every", "val_frames"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise TokenizerInputError(name, f"must be a positive integer, got {v!r}")
        for name in ("volume_frames", "frames_per_object", "warmup_steps"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise TokenizerInputError(name, f"must be an integer >= 0, got {v!r}")
        check_choice("lr_schedule", self.lr_schedule, LR_SCHEDULES)
        if not self.lr > 0:
            raise TokenizerInputError("lr", f"must be > 0, got {self.lr}")
        check_choice("device", self.device, DEVICES)


@dataclass(frozen=True)
class TrainResult:
    """What a run ended with.

    Attributes:
        checkpoint: the last checkpoint directory.
        step: steps done.
        metrics: the last validation metrics (only ``train_cuc_<codebook>`` without a val
            split: the fraction of entries assigned during the steps since the previous
            validation, the paper's training-round CUC).
        frames_per_second: training throughput of this invocation.
    """

    checkpoint: str
    step: int
    metrics: dict[str, float]
    frames_per_second: float


def pick_device(name: str) -> torch.device:
    """``"auto"``: CUDA when available, else CPU."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise TokenizerInputError("device", "'cuda' was asked for but no CUDA device is present")
    return torch.device(name)


def batch_indices(step: int, n: int, batch_size: int, seed: int) -> torch.Tensor:
    """Frame indices of one step: epoch-wise permutations seeded by (seed, epoch).

    A pure function of its arguments, so a resumed run sees exactly the batches it would have.
    """
    per_epoch = max(1, n // batch_size)
    epoch, k = divmod(step, per_epoch)
    g = torch.Generator().manual_seed(seed * 1_000_003 + epoch)
    perm = torch.randperm(n, generator=g)
    return perm[k * batch_size : (k + 1) * batch_size]


def learning_rate(step: int, cfg: TrainConfig) -> float:
    """Learning rate of optimisation step ``step`` (0-based) under ``cfg``'s schedule."""
    if cfg.lr_schedule == "constant":
        return cfg.lr
    if step < cfg.warmup_steps:
        return cfg.lr * (step + 1) / cfg.warmup_steps
    span = max(1, cfg.steps - cfg.warmup_steps)
    t = min(1.0, (step - cfg.warmup_steps) / span)
    return cfg.lr * (MIN_LR_FACTOR + (1 - MIN_LR_FACTOR) * 0.5 * (1 + math.cos(math.pi * t)))


class ObjectGroupedSampler:
    """Batches of a few objects with several random frames each (a pure function of the step).

    Args:
        object_index: (N,) int64 object of each frame.
        batch_size: frames per batch.
        frames_per_object: frames drawn from each chosen object.
        seed: seed (with the step) of every draw.
    """

    def __init__(
        self, object_index: torch.Tensor, batch_size: int, frames_per_object: int, seed: int
    ):
        self.order = torch.argsort(object_index, stable=True)
        counts = torch.bincount(object_index)
        self.objects = counts.nonzero().flatten()
        self.sizes = counts[self.objects]
        self.starts = torch.cumsum(counts, 0)[self.objects] - self.sizes
        self.per = frames_per_object
        self.groups = min(len(self.objects), max(1, batch_size // frames_per_object))
        self.seed = seed

    def indices(self, step: int) -> torch.Tensor:
        """(groups * frames_per_object,) frame indices of step ``step``."""
        g = torch.Generator().manual_seed(self.seed * 1_000_003 + 7919 * step + 1)
        pick = torch.multinomial(self.sizes.double(), self.groups, replacement=False, generator=g)
        u = torch.rand(self.groups, self.per, generator=g, dtype=torch.float64)
        offs = (u * self.sizes[pick, None]).long().clamp(max=self.sizes[pick, None] - 1)
        return self.order[(self.starts[pick, None] + offs).flatten()]


def _interrupted_message(cfg: TrainConfig, step: int, last_ck: str, last_step: int) -> str:
    """What Ctrl-C kept of a run, and how to resume it."""
    again = shlex.join(["haoi", "train", "tokenizer", "--data", cfg.data, "--out", cfg.out,
                        "--steps", str(cfg.steps)])  # fmt: skip
    if not last_ck:
        return (
            f"stopped at step {step} of {cfg.steps}, before the first checkpoint (step "
            f"{min(cfg.val_every, cfg.steps)}); nothing to resume: run '{again}' (with the same "
            "other options) to start over"
        )
    return (
        f"stopped at step {step} of {cfg.steps}; the last checkpoint is {last_ck!r} (step "
        f"{last_step}); resume from it with '{again}' (with the same other options; resuming is "
        "the default)"
    )


def _load_tables(cfg: TrainConfig, num_points: int) -> tuple[FrameTable, FrameTable | None]:
    train = HaoiLangDataset(cfg.data, split="train", categories=cfg.categories)
    table = FrameTable(train, num_points)
    if len(table) == 0:
        raise TokenizerInputError("data", f"the train split of {cfg.data!r} has no frames")
    val_ds = HaoiLangDataset(cfg.data, split="val", categories=cfg.categories)
    val = FrameTable(val_ds, num_points, max_frames=cfg.val_frames) if len(val_ds) else None
    return table, val


def train_tokenizer(cfg: TrainConfig, config: TokenizerConfig | None = None) -> TrainResult:
    """Trains (or resumes training) a tokenizer.

    Everything that can be checked (the run directory, the dataset, the device, a checkpoint
    to resume) is checked before the run directory is created; if the run is refused later
    during its set-up, a directory it created is removed again.

    Args:
        cfg: the run's arguments.
        config: the tokenizer configuration (default: the paper's); on resume it must match the
            checkpoint's, or be ``None`` to take the checkpoint's.

    Returns:
        The :class:`TrainResult`.

    Raises:
        TokenizerInputError: ``cfg.out`` is an existing file, or a bad argument.
        SchemaVersionError, DatasetError: an unusable dataset.
        CheckpointError: a damaged checkpoint, or a configuration other than the checkpoint's.
        RunInterruptedError: Ctrl-C (``KeyboardInterrupt``) during training; it names the last
            checkpoint, from which the same call resumes.
    """
    if os.path.exists(cfg.out) and not os.path.isdir(cfg.out):
        raise TokenizerInputError(
            "out", f"{cfg.out!r} is an existing file, not a run directory; give a new "
            "directory, or the run directory to resume"
        )  # fmt: skip
    exists = os.path.isdir(cfg.out)
    ck = load_checkpoint(cfg.out) if cfg.resume and exists and resolve_checkpoint(cfg.out) else None
    if ck is not None:
        if config is not None and config != ck.config:
            raise CheckpointError(ck.path, "the run was started with another TokenizerConfig; "
                                  "pass the same one (or none), or use a new --out")  # fmt: skip
        config = ck.config
    config = config or TokenizerConfig()
    device = pick_device(cfg.device)
    table, val = _load_tables(cfg, config.num_points)
    make_dirs(cfg.out, "run directory")
    try:
        torch.manual_seed(cfg.seed)
        model = build_model(config).to(device)
        params = [p for p in model.parameters() if p.requires_grad]
        opt = torch.optim.Adam(params, lr=cfg.lr)
        step = 0
        history: list = []
        if ck is not None:
            load_model_state(model, ck.model_state, ck.path)
            rng = ck.optimizer_state.pop(RNG_KEY, None)
            unflatten_optimizer(opt, ck.optimizer_state, ck.state["optimizer"])
            if rng is not None:
                torch.set_rng_state(rng)
            step = ck.step
            history = list(ck.state.get("history", []))
        with open(os.path.join(cfg.out, TRAIN_CONFIG_FILE), "w") as f:
            json.dump(asdict(cfg), f, indent=2)
        log = ScalarLog(cfg.out, after_step=step if ck is not None else 0)
    except BaseException:
        if not exists:  # refused during set-up: leave no directory behind
            shutil.rmtree(cfg.out, ignore_errors=True)
        raise
    metrics: dict[str, float] = dict(history[-1]["metrics"]) if history else {}
    last_ck = ck.path if ck is not None else ""
    last_step = step
    bar = None
    if cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, initial=step, desc="tokenizer", unit="step")
    t0, frames_done = time.perf_counter(), 0
    sampler = None
    if cfg.frames_per_object:
        sampler = ObjectGroupedSampler(
            table.object_index, cfg.batch_size, min(cfg.frames_per_object, cfg.batch_size), cfg.seed
        )
    model.train()
    try:
        while step < cfg.steps:
            if sampler is not None:
                idx = sampler.indices(step)
            else:
                idx = batch_indices(step, len(table), cfg.batch_size, cfg.seed)
            batch = table.batch(idx)
            for group in opt.param_groups:
                group["lr"] = learning_rate(step, cfg)
            _, loss = model(batch)
            opt.zero_grad(set_to_none=True)
            loss.total.backward()
            if cfg.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip)
            opt.step()
            step += 1
            frames_done += len(idx)
            scalars = {"train/total": float(loss.total.detach())}
            scalars.update({f"train/{k}": float(v.detach()) for k, v in loss.terms.items()})
            log.add(step, scalars)
            if bar is not None:
                bar.update(1)
                bar.set_postfix(loss=f"{scalars['train/total']:.3g}")
            if step % cfg.val_every == 0 or step == cfg.steps:
                if val is not None:
                    metrics = evaluate(model, val, volume_frames=cfg.volume_frames)
                    log.add(step, {f"val/{k}": v for k, v in metrics.items() if k != "frames"})
                    model.train()
                metrics = dict(metrics)
                for book, vq in model.codebooks.items():
                    # the ModuleDict holds only VectorQuantizers
                    metrics[f"train_cuc_{book}"] = cast(VectorQuantizer, vq).training_coverage()
                log.add(step, {f"train/cuc_{book}": metrics[f"train_cuc_{book}"]
                               for book in model.codebooks})  # fmt: skip
                history.append({"step": step, "metrics": metrics})
                tensors, groups = flatten_optimizer(opt)
                tensors[RNG_KEY] = torch.get_rng_state()
                train_args = {f.name: getattr(cfg, f.name) for f in fields(cfg)}
                state = {"optimizer": groups, "history": history, "train_config": train_args}
                last_ck = save_checkpoint(cfg.out, config, model.state_dict(), step, tensors, state)
                last_step = step
                log.plot()
    except KeyboardInterrupt:
        if bar is not None:
            bar.close()
        raise RunInterruptedError(_interrupted_message(cfg, step, last_ck, last_step)) from None
    if bar is not None:
        bar.close()
    dt = time.perf_counter() - t0
    return TrainResult(last_ck, step, metrics, frames_done / dt if frames_done else 0.0)
