"""Training the language model: corpora, AdamW, L_NLL + lambda_temp L_temp, validation, logs,
checkpoints, resume, and data parallelism under ``torchrun``.

Data parallelism: launched by ``torchrun --nproc_per_node N -m policies.lm ...`` (or with
``WORLD_SIZE`` set), every rank builds the same global batch (a pure function of the step and
seed), takes its share of the examples, and divides its summed NLL by the global batch's target
count times the world size, so the averaged gradient is the one-process gradient of the same
global batch (gloo on CPU, NCCL on CUDA).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict, dataclass, fields, replace

import numpy as np
import torch

from haoi_envs.errors import check_choice
from policies.checkpoints import flatten_optimizer, unflatten_optimizer
from policies.lm.batches import Batch, BatchMaker, batch_sequences
from policies.lm.checkpoint import (
    TOKENIZER_DIR,
    check_tokenizer,
    copy_tokenizer,
    load_lm_checkpoint,
    load_model_state,
    resolve_lm_checkpoint,
    save_lm_checkpoint,
    tokenizer_checksum,
)
from policies.lm.config import TASKS, LMConfig, _check_float, _check_int, _JsonConfig
from policies.lm.corpus import Corpus, load_corpus
from policies.lm.errors import LMCheckpointError, LMInputError
from policies.lm.model import LMOutput, ManipulationLM
from policies.lm.temporal_loss import joint_value_loss, soft_latents, temporal_loss
from policies.lm.text_encoder import SentenceEncoder

TRAIN_CONFIG_FILE = "lm_train_config.json"
CORPUS_DIR = "corpus"
RNG_KEY = "rng.torch"
STAGES = ("full", "align", "instruct")
"""``full``: every weight learns (the small backbone). With the Hugging Face backbone, the
paper's two stages: ``align`` (only the new token embeddings and projections learn), then
``instruct`` (LoRA on the backbone; the stage-1 embeddings frozen)."""


@dataclass(frozen=True)
class LMTrainConfig(_JsonConfig):
    """Arguments of one training run of the language model.

    Attributes:
        data: HAOI-Lang dataset directory.
        tokenizer: the frozen tokenizer's run (or checkpoint) directory.
        out: run directory (checkpoints, corpus cache, logs, curves).
        steps: optimisation steps.
        batch_size: examples per step (the global batch under data parallelism).
        lr: peak AdamW learning rate.
        weight_decay: AdamW weight decay.
        lr_schedule: ``"cosine"`` (warm-up, then decay to 5%) or ``"constant"``.
        warmup_steps: linear warm-up steps.
        val_every: steps between validations and checkpoints (the last step always does both).
        val_sequences: held-out sequences (``val`` split) scored per task at validation.
        seed: seed of the initialisation, batches, prompts and corruption.
        device: ``"auto"`` (CUDA when present), ``"cpu"`` or ``"cuda"``.
        categories: categories to train on (``None``: all).
        grad_clip: gradient norm clip (0: none).
        search: the tokenizer encoder's search when tokenising the data.
        stage: one of :data:`STAGES`.
        progress: show a progress bar.
        resume: continue from the run's latest checkpoint.
    """

    data: str
    tokenizer: str
    out: str
    steps: int = 3000
    batch_size: int = 32
    lr: float = 5e-4
    weight_decay: float = 0.01
    lr_schedule: str = "cosine"
    warmup_steps: int = 100
    val_every: int = 500
    val_sequences: int = 128
    seed: int = 0
    device: str = "auto"
    categories: tuple[str, ...] | None = None
    grad_clip: float = 1.0
    search: int = 8
    stage: str = "full"
    progress: bool = True
    resume: bool = True

    def __post_init__(self) -> None:
        for name in ("data", "tokenizer", "out"):
            object.__setattr__(self, name, os.fspath(getattr(self, name)))
        if self.categories is not None:
            object.__setattr__(self, "categories", tuple(self.categories))
        for name in ("steps", "batch_size", "val_every", "val_sequences", "search"):
            _check_int(name, getattr(self, name), 1)
        _check_int("warmup_steps", self.warmup_steps, 0)
        _check_int("seed", self.seed, 0)
        _check_float("lr", self.lr, 0.0, open_lo=True)
        _check_float("weight_decay", self.weight_decay, 0.0)
        _check_float("grad_clip", self.grad_clip, 0.0)
        check_choice("lr_schedule", self.lr_schedule, ("constant", "cosine"))
        check_choice("device", self.device, ("auto", "cpu", "cuda"))
        check_choice("stage", self.stage, STAGES)


@dataclass(frozen=True)
class LMTrainResult:
    """What a run ended with.

    Attributes:
        checkpoint: the last checkpoint directory.
        step: steps done.
        metrics: the last validation metrics.
        tokens_per_second: target ids trained on per second by this invocation.
        losses: the training loss of each step of this invocation.
    """

    checkpoint: str
    step: int
    metrics: dict[str, float]
    tokens_per_second: float
    losses: list[float]


def build_model(config: LMConfig, stage: str = "full") -> torch.nn.Module:
    """The network of a configuration (small backbone, or Hugging Face with LoRA)."""
    if config.backbone == "hf":
        from policies.lm.hf_backbone import HFManipulationLM

        return HFManipulationLM(config, stage=stage)
    return ManipulationLM(config)


def _dist() -> tuple[int, int]:
    """(rank, world size); initialises the process group under torchrun."""
    world = int(os.environ.get("WORLD_SIZE", "1"))
    if world <= 1:
        return 0, 1
    import torch.distributed as dist

    if not dist.is_initialized():
        backend = "nccl" if torch.cuda.is_available() else "gloo"
        dist.init_process_group(backend)
    return dist.get_rank(), dist.get_world_size()


class Objective:
    """L_NLL (its grasp keyframe weighted by ``grasp_weight``) + lambda_temp L_temp +
    lambda_joint L_J of a batch (each term switchable by the configuration).

    Args:
        config: the language model's configuration.
        tokenizer: the frozen tokenizer (decodes soft tokens for L_temp and L_J).
        corpus: the corpus the batches index (objects, moved joints, joint types).
    """

    def __init__(self, config: LMConfig, tokenizer, corpus: Corpus):
        self.config = config
        self.tok = tokenizer
        bank = tokenizer.objects
        self.bank_index = torch.tensor([bank.add_key(k) for k in corpus.object_keys])
        self.corpus = corpus
        for p in tokenizer.model.parameters():
            p.requires_grad_(False)

    def soft_terms(self, model, out: LMOutput, batch: Batch) -> dict[str, torch.Tensor]:
        """L_temp and L_J of a batch's outputs, from one decoding of the soft tokens
        (:mod:`policies.lm.temporal_loss`): ``{"temp": ..., "joint": ...}``, each term only
        where its weight is positive."""
        c = self.config
        tm = self.tok.model
        names = c.token_names
        books = [tm.codebook(n).embedding.to(out.logits.device) for n in names]
        vocab = getattr(model, "module", model).vocab  # unwrap DistributedDataParallel
        z, valid = soft_latents(out, batch.output_frames, books, vocab)
        B, M = valid.shape
        seqs = batch.sequences.cpu().numpy()
        obj = self.bank_index[self.corpus.object_id[seqs]].repeat_interleave(M)
        joint = torch.as_tensor(self.corpus.joint[seqs]).repeat_interleave(M)
        flat = z.reshape(B * M, len(names), -1)
        lat = {n: flat[:, k] for k, n in enumerate(names)}
        rot6, trans, jv = tm.decode_latents(lat, obj, self.tok.objects, joint)
        if jv is None:  # a tokenizer without J: neither term has anything to compare
            zero = out.logits.sum() * 0.0
            weights = {"temp": c.lambda_temp, "joint": c.lambda_joint}
            return {k: zero for k, w in weights.items() if w > 0}
        rev = torch.as_tensor(self.corpus.revolute[seqs], device=rot6.device)
        terms = {}
        if c.lambda_temp > 0:
            terms["temp"] = temporal_loss(
                rot6.view(B, M, 6), trans.view(B, M, 3), jv.view(B, M, 3), valid, rev
            )
        if c.lambda_joint > 0:
            axis, _, _ = self.tok.objects.joint_frames(obj.to(jv.device), joint.to(jv.device))
            frames = batch.output_frames.cpu().clamp(min=0).numpy()
            real = torch.as_tensor(self.corpus.joint_value[seqs[:, None], frames], device=jv.device)
            terms["joint"] = joint_value_loss((jv * axis).sum(-1).view(B, M), real, valid, rev)
        return terms

    def __call__(
        self, model, batch: Batch, token_count: int, step: int, scale: float = 1.0
    ) -> tuple[torch.Tensor, dict[str, float]]:
        """(loss to back-propagate, logged terms)."""
        c = self.config
        id_weights = batch.weights if c.grasp_weight != 1.0 else None
        out, loss = model(
            batch.cond,
            batch.ids,
            batch.frames,
            batch.targets,
            batch.rows,
            token_count=token_count,
            weights=id_weights,
        )
        terms = {"nll_per_id": float(loss.terms["nll"].detach()) * scale}
        total = loss.total * scale if c.use_nll else loss.total * 0.0
        if (c.lambda_temp > 0 or c.lambda_joint > 0) and step % c.temp_every == 0:
            weights = {"temp": c.lambda_temp, "joint": c.lambda_joint}
            for name, value in self.soft_terms(model, out, batch).items():
                terms[name] = float(value.detach())
                total = total + weights[name] * value
        return total, terms


@torch.no_grad()
def validate(model, maker: BatchMaker, n: int, device, batch_size: int = 32) -> dict[str, float]:
    """Held-out NLL per id and next-id accuracy per task (teacher-forced, fixed splits)."""
    model.eval()
    seqs = np.linspace(0, len(maker.corpus) - 1, min(n, len(maker.corpus))).round().astype(int)
    metrics: dict[str, float] = {}
    for task in TASKS:
        tot, hit, cnt = 0.0, 0, 0
        for i in range(0, len(seqs), batch_size):
            b = maker.make(seqs[i : i + batch_size], None, task=task).to(device)
            out, _ = model(b.cond, b.ids, b.frames, b.targets, b.rows, token_count=1)
            tot += float(
                torch.nn.functional.cross_entropy(out.logits, out.targets, reduction="sum")
            )
            hit += int((out.logits.argmax(-1) == out.targets).sum())
            cnt += len(out.targets)
        metrics[f"{task}_nll"] = tot / max(cnt, 1)
        metrics[f"{task}_accuracy"] = hit / max(cnt, 1)
    model.train()
    return metrics


def _lm_config(
    cfg: LMTrainConfig, base: LMConfig | None, tokenizer, sha: str, corpus: Corpus
) -> LMConfig:
    base = base or LMConfig()
    tc = tokenizer.config
    # The output's frame period: keyframes lie (T - 1) / (K - 1) source frames apart and are
    # upsampled to frame_stride frames each.
    spacing = float(np.mean((corpus.num_source_frames - 1) / np.maximum(corpus.lengths - 1, 1)))
    dt = corpus.timestep * spacing / base.frame_stride
    return replace(
        base,
        token_names=tuple(tc.token_names),
        codebook_size=int(tc.codebook_size),
        tokenizer_sha256=sha,
        timestep=round(dt, 9),
    )


def train_lm(cfg: LMTrainConfig, config: LMConfig | None = None) -> LMTrainResult:
    """Trains (or resumes training) the manipulation language model.

    Args:
        cfg: the run's arguments.
        config: the model's configuration (its tokenizer fields are filled from the tokenizer);
            on resume it must match the checkpoint's, or be ``None`` to take it.

    Raises:
        LMInputError: an unusable dataset split or argument.
        LMCheckpointError: a damaged checkpoint, or one of another configuration or tokenizer.
        CheckpointError: the tokenizer run is unusable.
    """
    from policies.tokenizer import Tokenizer
    from policies.tokenizer.trainer import learning_rate, pick_device

    rank, world = _dist()
    if cfg.batch_size % world:
        raise LMInputError(
            "batch_size", f"{cfg.batch_size} is not divisible by the world size {world}"
        )
    if os.path.exists(cfg.out) and not os.path.isdir(cfg.out):
        raise LMInputError("out", f"{cfg.out!r} exists and is not a directory")
    ck = None
    if cfg.resume and os.path.isdir(cfg.out) and resolve_lm_checkpoint(cfg.out):
        ck = load_lm_checkpoint(cfg.out)
    tok_src = os.path.join(cfg.out, TOKENIZER_DIR) if ck is not None else cfg.tokenizer
    tok_ck, sha = tokenizer_checksum(tok_src)
    if ck is not None:
        _, given = tokenizer_checksum(cfg.tokenizer)
        if given != sha:
            raise LMCheckpointError(
                ck.path,
                "the run was trained with another tokenizer; pass "
                "the same --tokenizer or use a new --out",
            )
    device = pick_device(cfg.device)
    tokenizer = Tokenizer.load(tok_ck, device=device)
    cache = os.path.join(cfg.out, CORPUS_DIR)
    probe = config or (ck.config if ck is not None else LMConfig())
    os.makedirs(cfg.out, exist_ok=True)
    train, val = (
        load_corpus(cfg.data, split, tokenizer, sha, probe, cache, cfg.search,
                    cfg.progress and rank == 0, cfg.categories)
        for split in ("train", "val")
    )  # fmt: skip
    if ck is not None:
        if config is not None and _lm_config(cfg, config, tokenizer, sha, train) != ck.config:
            raise LMCheckpointError(
                ck.path,
                "the run was started with another LMConfig; pass "
                "the same one (or none), or use a new --out",
            )
        config = ck.config
    else:
        config = _lm_config(cfg, config, tokenizer, sha, train)
    check_tokenizer(config, tokenizer, sha, cfg.tokenizer)
    if rank == 0:
        copy_tokenizer(cfg.out, tok_ck)
    torch.manual_seed(cfg.seed)
    ck_stage = ck.state.get("stage", "full") if ck is not None else cfg.stage
    model = build_model(config, ck_stage).to(device)
    step, history = 0, []
    if ck is not None:
        load_model_state(model, ck.model_state, ck.path)
    if ck_stage != cfg.stage:  # the next stage starts from the last one's weights
        model.to_stage(cfg.stage)  # type: ignore[operator]
        model.to(device)
    params = [p for p in model.parameters() if p.requires_grad]
    opt = torch.optim.AdamW(params, lr=cfg.lr, weight_decay=cfg.weight_decay)
    if ck is not None:
        rng_state = ck.optimizer_state.pop(RNG_KEY, None)
        if ck_stage == cfg.stage:
            unflatten_optimizer(opt, ck.optimizer_state, ck.state["optimizer"])
            step = ck.step
            history = list(ck.state.get("history", []))
        if rng_state is not None:
            torch.set_rng_state(rng_state)
    ddp = model
    if world > 1:
        from torch.nn.parallel import DistributedDataParallel

        ddp = DistributedDataParallel(model)
    encoder = SentenceEncoder(config.max_text_tokens)
    maker, val_maker = BatchMaker(train, config, encoder), BatchMaker(val, config, encoder)
    maker.warm()
    val_maker.warm()
    objective = Objective(config, tokenizer, train)
    if rank == 0:
        with open(os.path.join(cfg.out, TRAIN_CONFIG_FILE), "w") as f:
            json.dump(asdict(cfg), f, indent=2)
    from policies.tokenizer.scalar_log import ScalarLog

    log = ScalarLog(cfg.out, after_step=step if ck is not None else 0) if rank == 0 else None
    bar = None
    if cfg.progress and rank == 0:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, initial=step, desc="lm", unit="step")
    metrics: dict[str, float] = dict(history[-1]["metrics"]) if history else {}
    last = ck.path if ck is not None else ""
    t0, ids_done, losses = time.perf_counter(), 0, []
    model.train()
    try:
        while step < cfg.steps:
            seqs = batch_sequences(step, len(train), cfg.batch_size, cfg.seed)
            rng = np.random.default_rng([cfg.seed, step, 1])
            full = maker.make(seqs, rng)
            count = full.num_targets
            share = cfg.batch_size // world
            mine = slice(rank * share, (rank + 1) * share)
            batch = (full.take(mine) if world > 1 else full).to(device)
            for group in opt.param_groups:
                group["lr"] = learning_rate(step, cfg)  # type: ignore[arg-type]
            loss, terms = objective(ddp, batch, count, step, scale=float(world))
            opt.zero_grad(set_to_none=True)
            loss.backward()
            if cfg.grad_clip > 0:
                torch.nn.utils.clip_grad_norm_(params, cfg.grad_clip)
            opt.step()
            step += 1
            ids_done += count
            losses.append(float(loss.detach()) / world)
            if log is not None:
                log.add(step, {f"train/{k}": v for k, v in terms.items()})
            if bar is not None:
                bar.update(1)
                bar.set_postfix(nll=f"{terms['nll_per_id']:.3f}")
            if step % cfg.val_every == 0 or step == cfg.steps:
                if rank == 0:
                    metrics = validate(model, val_maker, cfg.val_sequences, device)
                    assert log is not None
                    log.add(step, {f"val/{k}": v for k, v in metrics.items()})
                    history.append({"step": step, "metrics": metrics})
                    tensors, groups = flatten_optimizer(opt)
                    tensors[RNG_KEY] = torch.get_rng_state()
                    state = {
                        "optimizer": groups,
                        "history": history,
                        "stage": cfg.stage,
                        "train_config": {f.name: getattr(cfg, f.name) for f in fields(cfg)},
                    }
                    last = save_lm_checkpoint(
                        cfg.out, config, model.state_dict(), step, tensors, state
                    )
                    log.plot()
    finally:
        if bar is not None:
            bar.close()
    dt = time.perf_counter() - t0
    return LMTrainResult(last, step, metrics, ids_done / dt if ids_done else 0.0, losses)


def main(argv: list[str] | None = None) -> int:
    """``python -m policies.lm --data D --tokenizer T --out R [--steps N ...]`` (the entry point
    ``torchrun`` launches; ``haoi train lm`` takes the same flags)."""
    import argparse

    from policies.lm.cli import add_train_lm_arguments, train_lm_from_args

    p = argparse.ArgumentParser(prog="python -m policies.lm")
    add_train_lm_arguments(p)
    return train_lm_from_args(p.parse_args(argv))
