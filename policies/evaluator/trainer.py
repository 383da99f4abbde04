"""Training the evaluator contrastively on a dataset's train split (``haoi train evaluator``).

Each step draws ``batch_size`` matched (instruction, motion) pairs of the train split; every
other pair of the batch is a negative, except pairs of the same instruction text. Validation
on the val split (held-out instances) reports R-precision top-1/3 and MMDist in pools of 32; a
checkpoint (safetensors + JSON, atomic) follows every validation, and a run resumes from its
last one with the same batches.
"""

from __future__ import annotations

import json
import logging
import os
import time
from dataclasses import asdict, dataclass, fields

import numpy as np
import torch

from policies.checkpoints import flatten_optimizer, resolve_run_checkpoint, unflatten_optimizer
from policies.evaluator.checkpoint import KIND, load_evaluator, manifest_sha256, save_evaluator
from policies.evaluator.config import EvaluatorConfig, EvaluatorTrainConfig
from policies.evaluator.errors import EvaluatorCheckpointError, EvaluatorInputError
from policies.evaluator.features import FeatureExtractor, text_inputs
from policies.evaluator.metrics import R_PRECISION_POOL, mm_dist, r_precision
from policies.evaluator.model import Evaluator
from policies.evaluator.motions import MotionSet, load_motions

logger = logging.getLogger(__name__)

TRAIN_CONFIG_FILE = "evaluator_train_config.json"
RNG_KEY = "rng.torch"
"""The torch random state (dropout) saved with the optimizer's tensors."""


@dataclass(frozen=True)
class EvaluatorTrainResult:
    """What a training run ended with.

    Attributes:
        checkpoint: the last checkpoint's directory.
        step: steps done.
        metrics: the last validation's metrics (empty without a val split).
        pairs_per_second: training throughput of this call.
    """

    checkpoint: str
    step: int
    metrics: dict
    pairs_per_second: float


def separation(extractor: FeatureExtractor, motions: MotionSet, seed: int = 0) -> dict:
    """How well the evaluator separates matched from mismatched pairs of a motion set.

    Returns:
        ``r_precision_top1/2/3`` (pools of 32), ``mmdist`` (matched pairs) and
        ``mmdist_mismatched`` (each motion against a shuffled text).
    """
    t, m = extractor.text(motions), extractor.motion(motions)
    r = r_precision(t, m, R_PRECISION_POOL, 3, seed)
    perm = np.random.default_rng(seed).permutation(len(t))
    return {
        "r_precision_top1": float(r[0]),
        "r_precision_top2": float(r[1]),
        "r_precision_top3": float(r[2]),
        "mmdist": mm_dist(t, m),
        "mmdist_mismatched": mm_dist(t[perm], m),
    }


def train_evaluator(
    cfg: EvaluatorTrainConfig, config: EvaluatorConfig | None = None
) -> EvaluatorTrainResult:
    """Trains (or resumes) an evaluator.

    Args:
        cfg: the run's arguments.
        config: the architecture (its dataset fields are filled in); on resume it must match
            the checkpoint's, or be ``None`` to take it.

    Raises:
        EvaluatorInputError: an unusable dataset or argument.
        EvaluatorCheckpointError: a damaged checkpoint, or one of another configuration or
            dataset.
        RunInterruptedError: Ctrl-C; it names the last checkpoint, from which the same call
            resumes.
    """
    from haoi_envs.data.schema import SCHEMA_VERSION
    from policies.tokenizer.trainer import batch_indices, learning_rate, pick_device

    if os.path.exists(cfg.out) and not os.path.isdir(cfg.out):
        raise EvaluatorInputError("out", f"{cfg.out!r} exists and is not a directory")
    sha = manifest_sha256(cfg.data)
    ck_model: Evaluator | None = None
    ck_state: dict = {}
    if cfg.resume and os.path.isdir(cfg.out) and resolve_run_checkpoint(KIND, cfg.out):
        ck_model, ck_state = load_evaluator(cfg.out)
        if ck_model.config.dataset_manifest_sha256 != sha:
            raise EvaluatorCheckpointError(
                ck_state["path"], "the run was trained on another dataset; use a new --out"
            )
    base = config or (ck_model.config if ck_model is not None else EvaluatorConfig())
    config = EvaluatorConfig.from_dict(
        {**asdict(base), "dataset_manifest_sha256": sha, "schema_version": SCHEMA_VERSION}
    )
    if ck_model is not None and config != ck_model.config:
        raise EvaluatorCheckpointError(
            ck_state["path"],
            "the run was started with another EvaluatorConfig; pass the same "
            "one (or none), or use a new --out",
        )
    device = pick_device(cfg.device)
    train = load_motions(
        cfg.data, "train", config.frame_stride, config.max_frames, progress=cfg.progress
    )
    if len(train) < cfg.batch_size:
        raise EvaluatorInputError(
            "batch_size", f"{cfg.batch_size} is more than the {len(train)} training sequences"
        )
    try:
        val = load_motions(cfg.data, "val", config.frame_stride, config.max_frames)
    except EvaluatorInputError:
        val = None
    if val is not None and len(val) < R_PRECISION_POOL:
        val = None
    if val is None:
        logger.warning(
            "%r has fewer than %d val sequences: the evaluator trains without validation "
            "(build more instances per category)",
            cfg.data,
            R_PRECISION_POOL,
        )
    os.makedirs(cfg.out, exist_ok=True)
    torch.manual_seed(cfg.seed)
    model = (ck_model if ck_model is not None else Evaluator(config)).to(device)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    step, history = 0, []
    if ck_model is not None:
        tensors = dict(ck_state["optimizer_tensors"])
        rng = tensors.pop(RNG_KEY, None)
        unflatten_optimizer(opt, tensors, ck_state["optimizer"])
        if rng is not None:  # dropout draws continue as in an uninterrupted run
            torch.set_rng_state(rng)
        step = int(ck_state["step"])
        history = list(ck_state.get("history", []))
    states, mask = text_inputs(train.instruction, config.max_text_tokens)
    facts = torch.from_numpy(train.facts)
    motion = torch.from_numpy(train.motion_features())
    category = torch.from_numpy(train.category_index())
    text_id = torch.as_tensor(
        np.unique(np.asarray(train.instruction), return_inverse=True)[1], dtype=torch.long
    )
    with open(os.path.join(cfg.out, TRAIN_CONFIG_FILE), "w") as f:
        json.dump(asdict(cfg), f, indent=2)
    from policies.tokenizer.scalar_log import ScalarLog

    log = ScalarLog(cfg.out, after_step=step if ck_model is not None else 0)
    bar = None
    if cfg.progress:
        from tqdm import tqdm

        bar = tqdm(total=cfg.steps, initial=step, desc="evaluator", unit="step")
    metrics: dict = dict(history[-1]["metrics"]) if history else {}
    last = ck_state.get("path", "")
    t0, pairs = time.perf_counter(), 0
    model.train()
    try:
        while step < cfg.steps:
            idx = batch_indices(step, len(train), cfg.batch_size, cfg.seed)
            for group in opt.param_groups:
                group["lr"] = learning_rate(step, cfg)  # type: ignore[arg-type]
            tid = text_id[idx]
            _, loss = model(
                states[idx].float().to(device),
                mask[idx].to(device),
                facts[idx].to(device),
                motion[idx].to(device),
                category[idx].to(device),
                (tid[:, None] == tid[None]).to(device),
            )
            opt.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 1.0)
            opt.step()
            step += 1
            pairs += len(idx)
            log.add(step, {"train/infonce": float(loss.detach())})
            if bar is not None:
                bar.update(1)
                bar.set_postfix(loss=f"{float(loss):.3f}")
            if step % cfg.val_every == 0 or step == cfg.steps:
                if val is not None:
                    model.eval()
                    metrics = separation(FeatureExtractor(model, device), val, cfg.seed)
                    model.train()
                    log.add(step, {f"val/{k}": v for k, v in metrics.items()})
                history.append({"step": step, "metrics": metrics})
                tensors, groups = flatten_optimizer(opt)
                tensors[RNG_KEY] = torch.get_rng_state()
                state = {
                    "optimizer": groups,
                    "history": history,
                    "train_config": {f.name: getattr(cfg, f.name) for f in fields(cfg)},
                }
                last = save_evaluator(cfg.out, model, step, tensors, state)
                log.plot()
    except KeyboardInterrupt:
        from haoi_envs.errors import RunInterruptedError

        where = f"the last checkpoint is {last!r}" if last else "no checkpoint was written yet"
        raise RunInterruptedError(
            f"evaluator training stopped at step {step}: {where}; run the same command to resume"
        ) from None
    finally:
        if bar is not None:
            bar.close()
    dt = time.perf_counter() - t0
    return EvaluatorTrainResult(last, step, metrics, pairs / dt if pairs else 0.0)
