"""``haoi train ...``: training the policies' models (the tokenizer, the language model)."""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict

from haoi_envs.cli.outputs import add_overwrite_argument, add_quiet_argument, check_output
from policies.tokenizer.config import DEFAULT_SEARCH, VARIANTS, TokenizerConfig


def register(subparsers) -> None:
    """Adds ``train tokenizer``, ``train lm`` and ``train evaluator``."""
    p = subparsers.add_parser("train", help="train the policies' models")
    sub = p.add_subparsers(dest="train_command", metavar="MODEL", required=True)
    t = sub.add_parser("tokenizer", help="train the hierarchical VQ-VAE tokenizer <g, l, r, j>")
    t.add_argument("--data", required=True, metavar="DIR", help="HAOI-Lang dataset directory")
    t.add_argument(
        "--out", required=True, metavar="RUN", help="run directory (resumed if it exists)"
    )
    d = _train_defaults()
    t.add_argument("--steps", type=int, default=d["steps"],
                   help=f"optimisation steps (default {d['steps']})")  # fmt: skip
    t.add_argument("--batch-size", type=int, default=d["batch_size"],
                   help=f"frames per step (default {d['batch_size']})")  # fmt: skip
    t.add_argument("--lr", type=float, default=d["lr"],
                   help=f"Adam learning rate (default {d['lr']}; the paper's is 2e-5)")  # fmt: skip
    t.add_argument("--lr-schedule", choices=("constant", "cosine"), default=d["lr_schedule"],
                   help=f"learning-rate schedule (default {d['lr_schedule']})")  # fmt: skip
    t.add_argument("--frames-per-object", type=int, default=d["frames_per_object"], metavar="N",
                   help="frames drawn per object in a batch (0: uniform; default "
                   f"{d['frames_per_object']})")  # fmt: skip
    t.add_argument("--val-every", type=int, default=d["val_every"], metavar="N",
                   help="steps between validations and checkpoints (default "
                   f"{d['val_every']})")  # fmt: skip
    t.add_argument("--val-frames", type=int, default=d["val_frames"], metavar="N")
    t.add_argument(
        "--volume-frames",
        type=int,
        default=d["volume_frames"],
        metavar="N",
        help="validation frames for the approximate penetration volume (0: skip)",
    )
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto")
    t.add_argument("--categories", nargs="+", default=None, metavar="CATEGORY")
    t.add_argument("--variant", choices=sorted(VARIANTS), default=None,
                   help="token variant (default glrj = <g,l,r,j>)")  # fmt: skip
    t.add_argument("--codebook-size", type=int, default=None, metavar="K")
    t.add_argument("--codebook-dim", type=int, default=None, metavar="D")
    t.add_argument("--hidden-dim", type=int, default=None, metavar="H")
    t.add_argument("--num-points", type=int, default=None, metavar="N")
    t.add_argument("--ema", action="store_true", default=None, help="EMA codebook updates")
    t.add_argument("--shared-codebook", action="store_true", default=None)
    t.add_argument("--config", default=None, metavar="JSON",
                   help="a tokenizer_config.json to start from (flags override it)")  # fmt: skip
    t.add_argument("--no-resume", action="store_true", help="ignore an existing checkpoint")
    add_quiet_argument(t)
    t.set_defaults(func=run_train_tokenizer)
    from policies.lm.cli import add_train_lm_arguments, train_lm_from_args

    lm = sub.add_parser("lm", help="train the manipulation language model on a frozen tokenizer")
    add_train_lm_arguments(lm)
    lm.set_defaults(func=train_lm_from_args)
    from policies.evaluator.cli import add_train_evaluator

    add_train_evaluator(sub)


def _train_defaults() -> dict:
    from dataclasses import MISSING, fields

    from policies.tokenizer.trainer import TrainConfig

    return {f.name: f.default for f in fields(TrainConfig) if f.default is not MISSING}


_FLAG_FIELDS = ("variant", "codebook_size", "codebook_dim", "hidden_dim", "num_points", "ema",
                "shared_codebook")  # fmt: skip
"""Command-line flags that override TokenizerConfig fields of the same name."""


def tokenizer_config_from_args(args: argparse.Namespace) -> TokenizerConfig | None:
    """The TokenizerConfig the flags ask for, or ``None`` if none was given (resume's own)."""
    base: dict = {}
    if args.config:
        with open(args.config) as f:
            base = asdict(TokenizerConfig.from_json(f.read()))
    over = {f: getattr(args, f) for f in _FLAG_FIELDS if getattr(args, f) is not None}
    if not base and not over:
        return None
    return TokenizerConfig.from_dict({**base, **over})


def run_train_tokenizer(args: argparse.Namespace) -> int:
    """Runs ``haoi train tokenizer``; prints the last validation metrics as JSON."""
    from policies.tokenizer.trainer import TrainConfig, train_tokenizer

    cfg = TrainConfig(
        data=args.data, out=args.out, steps=args.steps, batch_size=args.batch_size, lr=args.lr,
        val_every=args.val_every, val_frames=args.val_frames, volume_frames=args.volume_frames,
        seed=args.seed, device=args.device, lr_schedule=args.lr_schedule,
        frames_per_object=args.frames_per_object,
        categories=tuple(args.categories) if args.categories else None,
        progress=not args.quiet, resume=not args.no_resume,
    )  # fmt: skip
    res = train_tokenizer(cfg, tokenizer_config_from_args(args))
    print(json.dumps({"checkpoint": res.checkpoint, "step": res.step,
                      "frames_per_second": round(res.frames_per_second, 1),
                      "metrics": res.metrics}, indent=2))  # fmt: skip
    return 0


def register_eval(subparsers) -> None:
    """Adds ``eval tokenizer``, ``eval generation`` and ``eval policy``."""
    p = subparsers.add_parser("eval", help="evaluate the policies' trained models")
    sub = p.add_subparsers(dest="eval_command", metavar="MODEL", required=True)
    t = sub.add_parser(
        "tokenizer",
        help="held-out reconstruction of a trained tokenizer: errors, codebook coverage, a video",
    )
    t.add_argument("--run", required=True, metavar="RUN", help="run or checkpoint directory")
    t.add_argument("--data", required=True, metavar="DIR", help="HAOI-Lang dataset directory")
    t.add_argument("--split", default="val", choices=("train", "val", "test"),
                   help="split to evaluate (default val: held-out instances)")  # fmt: skip
    t.add_argument("--frames", type=int, default=0, metavar="N",
                   help="at most N frames, evenly spaced (default 0: every frame)")  # fmt: skip
    t.add_argument("--volume-frames", type=int, default=16, metavar="N")
    t.add_argument("--search", type=int, default=DEFAULT_SEARCH, metavar="K",
                   help="the encoder decodes K candidates of <g> and <r> and keeps the nearest "
                   f"(default {DEFAULT_SEARCH}; 1: nearest codebook entries, faster)")  # fmt: skip
    t.add_argument("--index", type=int, default=0, help="sequence shown by --video (default 0)")
    t.add_argument(
        "--video",
        default=None,
        metavar="FILE",
        help="write sequence --index beside its reconstruction (.mp4 or .gif)",
    )
    t.add_argument("--device", choices=("auto", "cpu", "cuda"), default="auto")
    t.add_argument("--json", action="store_true", help="print the metrics as JSON")
    add_overwrite_argument(t, "an existing --video file")
    t.set_defaults(func=run_eval_tokenizer)
    from policies.evaluator.cli import add_eval_generation

    add_eval_generation(sub)
    from policies.imitation.cli import register_eval_policy

    register_eval_policy(sub, "policy")


def run_eval_tokenizer(args: argparse.Namespace) -> int:
    """Runs ``haoi eval tokenizer``: the split's metrics and, optionally, one sequence's video."""
    from haoi_envs.data import HaoiLangDataset
    from haoi_envs.errors import InvalidArgumentError
    from policies.tokenizer import FrameTable, Tokenizer, evaluate
    from policies.tokenizer.trainer import pick_device

    if args.video:
        check_output(args.video, overwrite=args.overwrite, what="video")
    tok = Tokenizer.load(args.run, device=pick_device(args.device))
    ds = HaoiLangDataset(args.data, split=args.split)
    if len(ds) == 0:
        raise InvalidArgumentError(f"the {args.split} split of {args.data!r} holds no sequences")
    table = FrameTable(ds, tok.config.num_points, max_frames=args.frames or None)
    m = evaluate(tok.model, table, volume_frames=args.volume_frames, search=args.search)
    if args.json:
        print(json.dumps(m, indent=2))
    else:
        print(f"{args.run}: {args.split} split, {int(m['frames'])} frames of {len(ds)} sequences")
        for k, v in m.items():
            if k != "frames":
                print(f"  {k:24s} {v:10.4f}")
    if args.video:
        from policies.tokenizer.reconstruction import reconstruct_sequence, render_reconstruction

        if not -len(ds) <= args.index < len(ds):
            raise InvalidArgumentError(
                f"--index {args.index} is out of range: the {args.split} split holds {len(ds)} "
                "sequences"
            )
        i = args.index % len(ds)
        record, obj = ds.record(i), ds.object(i)
        rec = reconstruct_sequence(tok, record, obj, search=args.search)
        path = render_reconstruction(record, obj, rec, args.video)
        print(f"sequence {i} ({obj.name}): {rec.summary()}; tokens {list(tok.config.token_names)}")
        print(path)
    return 0
