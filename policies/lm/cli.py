"""``haoi train lm`` and ``haoi generate``: training the language model and sampling from it."""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import MISSING, fields

from haoi_envs.cli.outputs import add_quiet_argument
from policies.lm.config import BACKBONES, TASKS


def _defaults(cls) -> dict:
    return {f.name: f.default for f in fields(cls) if f.default is not MISSING}


_MODEL_FLAGS: tuple[tuple[str, type[int] | type[float], str], ...] = (
    ("d_model", int, "embedding width"),
    ("num_layers", int, "transformer blocks"),
    ("num_heads", int, "attention heads"),
    ("frame_stride", int, "source frames per keyframe"),
    ("lambda_temp", float, "weight of L_temp (0: off)"),
    ("lambda_joint", float, "weight of L_J, the decoded joint value's error (0: off)"),
    ("grasp_weight", float, "weight of the NLL of generation's first keyframe, the grasp"),
    ("corrupt_prob", float, "input id corruption in training"),
    ("temp_every", int, "steps between L_temp evaluations"),
)
"""The :class:`~policies.lm.config.LMConfig` fields ``haoi train lm`` sets by flag."""


def add_train_lm_arguments(t: argparse.ArgumentParser) -> None:
    """The flags of ``haoi train lm`` (defaults read from the config dataclasses)."""
    from policies.lm.config import LMConfig
    from policies.lm.trainer import STAGES, LMTrainConfig

    d, m = _defaults(LMTrainConfig), _defaults(LMConfig)
    t.add_argument("--data", required=True, metavar="DIR", help="HAOI-Lang dataset directory")
    t.add_argument(
        "--tokenizer",
        required=True,
        metavar="TOKRUN",
        help="the frozen tokenizer's run (haoi train tokenizer)",
    )
    t.add_argument(
        "--out", required=True, metavar="RUN", help="run directory (resumed if it exists)"
    )
    t.add_argument(
        "--backbone",
        choices=BACKBONES,
        default=m["backbone"],
        help="small: a transformer trained from scratch (default); hf: a Hugging Face "
        "causal LM in --model-dir with LoRA",
    )
    t.add_argument(
        "--model-dir",
        default="",
        metavar="PATH",
        help="the Hugging Face model directory (--backbone hf)",
    )
    t.add_argument(
        "--stage",
        choices=STAGES,
        default=d["stage"],
        help="hf: align (new embeddings and projections) then instruct (LoRA)",
    )
    for name, kind, help_ in (
        ("steps", int, "optimisation steps"),
        ("batch_size", int, "examples per step"),
        ("lr", float, "peak AdamW learning rate"),
        ("val_every", int, "steps between validations and checkpoints"),
        ("val_sequences", int, "held-out sequences scored per task"),
        ("seed", int, "seed"),
        ("search", int, "tokenizer encoder search when tokenising the data"),
    ):
        t.add_argument(
            f"--{name.replace('_', '-')}",
            type=kind,
            default=d[name],
            help=f"{help_} (default {d[name]})",
        )
    for name, kind, help_ in _MODEL_FLAGS:
        t.add_argument(
            f"--{name.replace('_', '-')}",
            type=kind,
            default=None,
            help=f"{help_} (default {m[name]})",
        )
    t.add_argument("--no-nll", action="store_true", help="train without L_NLL (ablation)")
    t.add_argument("--categories", nargs="+", default=None, metavar="CATEGORY")
    t.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto")
    t.add_argument("--no-resume", action="store_true", help="ignore an existing checkpoint")
    add_quiet_argument(t)


def train_lm_from_args(args: argparse.Namespace) -> int:
    """Runs ``haoi train lm``; prints the last validation metrics as JSON."""
    from dataclasses import replace

    from policies.lm.config import LMConfig
    from policies.lm.trainer import LMTrainConfig, train_lm

    cfg = LMTrainConfig(
        data=args.data,
        tokenizer=args.tokenizer,
        out=args.out,
        steps=args.steps,
        batch_size=args.batch_size,
        lr=args.lr,
        val_every=args.val_every,
        val_sequences=args.val_sequences,
        seed=args.seed,
        device=args.device,
        categories=tuple(args.categories) if args.categories else None,
        search=args.search,
        stage=args.stage,
        progress=not args.quiet,
        resume=not args.no_resume,
    )
    over = {k: getattr(args, k) for k, _, _ in _MODEL_FLAGS if getattr(args, k) is not None}
    config = None
    if over or args.backbone != "small" or args.no_nll:
        config = replace(
            LMConfig(),
            backbone=args.backbone,
            hf_model_dir=args.model_dir,
            use_nll=not args.no_nll,
            **over,
        )
    res = train_lm(cfg, config)
    if int(os.environ.get("RANK", "0")):  # under torchrun, rank 0 reports
        return 0
    print(
        json.dumps(
            {
                "checkpoint": res.checkpoint,
                "step": res.step,
                "tokens_per_second": round(res.tokens_per_second, 1),
                "metrics": res.metrics,
            },
            indent=2,
        )
    )
    return 0


def register_generate(subparsers) -> None:
    """Adds ``haoi generate``."""
    g = subparsers.add_parser(
        "generate", help="sample MANO-like sequences for an object from an instruction"
    )
    g.add_argument("instruction", help='e.g. "Open the laptop\'s screen to 90 degrees."')
    g.add_argument("--run", required=True, metavar="RUN", help="a 'haoi train lm' run")
    g.add_argument(
        "--category", default=None, help="object category (default: read from the instruction)"
    )
    g.add_argument("--instance", type=int, default=0, help="object instance (default 0)")
    g.add_argument("--variant", default=None, help="object variant (cabinet door/drawer ...)")
    g.add_argument("--joint", type=int, default=None, help="joint to move (objects with several)")
    g.add_argument("--task", choices=TASKS, default="generation")
    g.add_argument(
        "--context",
        default=None,
        metavar="SEQ.npz",
        help="prediction/interpolation: a sequence (.npz with 'tokens' or the "
        "dataset's frame keys, e.g. a sample_K.npz)",
    )
    g.add_argument("--n", type=int, default=4, help="samples (default 4)")
    g.add_argument("--seed", type=int, default=0)
    g.add_argument("--temperature", type=float, default=1.0)
    g.add_argument("--top-k", type=int, default=0)
    g.add_argument("--top-p", type=float, default=0.95)
    g.add_argument(
        "--rerank",
        type=int,
        default=1,
        metavar="R",
        help="sample R x n and keep the n most consistent with the instruction's stated amount "
        "and side (default 1: as sampled)",
    )
    g.add_argument(
        "--free-side",
        action="store_true",
        help="let the grasp fall on any side and region, facing any way (default: on the side, "
        "at the region and facing the way the instruction names)",
    )
    g.add_argument(
        "--free-orientation",
        action="store_true",
        help="let the grasp's palm and fingers face any way (default: the way the instruction "
        "says, when it says)",
    )
    g.add_argument(
        "--free-amount",
        action="store_true",
        help="let the joint's tokens go anywhere (default: between the start and the amount "
        "the instruction states, closing once there)",
    )
    g.add_argument(
        "--free-reach",
        action="store_true",
        help="keep grasps whose fingertips are far from the moved part (default: draw those "
        "again with <g> entries that reach it)",
    )
    g.add_argument(
        "--free-push",
        action="store_true",
        help="keep grasps with nothing near the moved part's pushing side (default: draw those "
        "again; the way the joint goes is the words', else the sample's own motion)",
    )
    g.add_argument(
        "--free-grasp",
        action="store_true",
        help="prediction and interpolation: let <g> take any entry (default: the entries of "
        "the known frames)",
    )
    g.add_argument(
        "--free-follow",
        action="store_true",
        help="generation: keep the wrist as decoded (default: carried with the moved part by "
        "the decoded joint's change from the grasp keyframe on)",
    )
    g.add_argument(
        "--free-touch",
        action="store_true",
        help="generation: keep a carried grasp where it decoded (default: a hand left a little "
        "off the moved part's pushing side is moved onto it)",
    )
    g.add_argument(
        "--free-fingers",
        action="store_true",
        help="generation: keep every keyframe's fingers as decoded (default: a carried hand's "
        "fingers keep the grasp keyframe's articulation)",
    )
    g.add_argument(
        "--free-end",
        action="store_true",
        help="generation: end the joint's motion where its last token decodes (default: on "
        "the stated amount, where the instruction states one)",
    )
    g.add_argument("--out", required=True, metavar="DIR", help="output directory")
    g.add_argument("--overwrite", action="store_true", help="replace existing sample files")
    g.add_argument("--video", action="store_true", help="render each sample with the object")
    g.add_argument(
        "--physics",
        action="store_true",
        help="replay each sample with physics and report whether the joint reached "
        "the instructed target",
    )
    g.add_argument("--device", choices=("auto", "cpu", "cuda"), default="cpu")
    g.set_defaults(func=run_generate)


def run_generate(args: argparse.Namespace) -> int:
    """Runs ``haoi generate``: writes ``sample_K.npz`` files and ``summary.json``."""
    from haoi_envs.errors import InvalidArgumentError
    from haoi_envs.objects import make_object
    from policies.lm.errors import LMInputError
    from policies.lm.generate import SamplingConfig
    from policies.lm.instruction import parse_instruction
    from policies.lm.policy import TokenPolicy, load_sequence
    from policies.tokenizer.trainer import pick_device

    if not args.instruction.strip():
        raise LMInputError("instruction", "is empty; say what the hand should do")
    facts = parse_instruction(args.instruction)
    category = args.category or facts.category
    if category is None:
        from haoi_envs.constants import CATEGORIES

        raise LMInputError(
            "category",
            f"none named in {args.instruction!r}; pass --category (one of {', '.join(CATEGORIES)})",
        )
    if os.path.exists(args.out) and not os.path.isdir(args.out):
        raise InvalidArgumentError(f"--out {args.out!r} exists and is not a directory")
    names = [os.path.join(args.out, f"sample_{k}.npz") for k in range(args.n)]
    if args.context and os.path.abspath(args.context) in map(os.path.abspath, names):
        raise InvalidArgumentError(
            f"--context {args.context!r} would be overwritten by the output; choose another --out"
        )
    taken = [p for p in names if os.path.exists(p)]
    if taken and not args.overwrite:
        raise InvalidArgumentError(f"{taken[0]!r} exists; pass --overwrite or another --out")
    obj = make_object(category, args.instance, variant=args.variant)
    context = load_sequence(args.context) if args.context else None
    sampling = SamplingConfig(args.temperature, args.top_k, args.top_p)
    policy = TokenPolicy.load(args.run, device=pick_device(args.device))
    seqs = policy.propose(
        args.instruction,
        obj,
        args.task,
        context=context,
        n=args.n,
        seed=args.seed,
        joint=args.joint,
        sampling=sampling,
        rerank=args.rerank,
        keep_side=not args.free_side,
        keep_amount=not args.free_amount,
        keep_reach=not args.free_reach,
        keep_grasp=not args.free_grasp,
        follow=not args.free_follow,
        keep_orientation=not args.free_orientation,
        keep_push=not args.free_push,
        keep_touch=not args.free_touch,
        keep_fingers=not args.free_fingers,
        keep_end=not args.free_end,
    )
    os.makedirs(args.out, exist_ok=True)
    rows = []
    for k, s in enumerate(seqs):
        s.save(names[k])
        row = {
            "file": os.path.basename(names[k]),
            "frames": len(s.arrays["hand_rot"]),
            "keyframes": len(s.tokens),
            "joint_start": float(s.arrays["object_q"][0, s.meta["joint"]]),
            "joint_end": float(s.arrays["object_q"][-1, s.meta["joint"]]),
        }
        if args.physics:
            row.update(_physics_row(s, facts, obj))
        if args.video:
            from policies.lm.render import render_generated

            row["video"] = os.path.basename(
                render_generated(
                    s, os.path.join(args.out, f"sample_{k}.mp4"), title=args.instruction
                )
            )
        rows.append(row)
    summary = {
        "instruction": args.instruction,
        "category": category,
        "instance": args.instance,
        "task": args.task,
        "seed": args.seed,
        "run": os.path.abspath(args.run),
        "samples": rows,
    }
    from haoi_envs.data.shard import atomic_write_json

    atomic_write_json(os.path.join(args.out, "summary.json"), summary)
    for r in rows:
        line = (
            f"{r['file']}: {r['frames']} frames, joint {r['joint_start']:.3f} -> "
            f"{r['joint_end']:.3f}"
        )
        if "physics_success" in r:
            line += (
                f", physics reached {r['physics_reached']:.3f} of target "
                f"{r['physics_target']:.3f}: " + ("OK" if r["physics_success"] else "missed")
            )
        print(line)
    return 0


def _physics_row(seq, facts, obj) -> dict:
    import numpy as np

    from policies.lm.physics_check import physics_check

    j = seq.meta["joint"]
    lo, hi = (float(v) for v in obj.joint_ranges[j])
    q0 = float(seq.arrays["object_q"][0, j])
    delta = facts.delta(q0, lo, hi)
    target = None if delta is None else float(np.clip(q0 + delta, lo, hi))
    r = physics_check(seq.as_dict(), obj.category, obj.instance, obj.variant or None, target)
    return {"physics_target": r.target, "physics_reached": r.reached, "physics_success": r.success}
