"""``haoi train evaluator`` and ``haoi eval generation``."""

from __future__ import annotations

import argparse
import json
from dataclasses import MISSING, fields

from haoi_envs.cli.outputs import add_overwrite_argument, add_quiet_argument
from policies.evaluator.config import EvaluatorTrainConfig
from policies.evaluator.report import LM_VARIANTS, TASK_NAMES, ReportConfig


def _defaults(cls) -> dict:
    return {f.name: f.default for f in fields(cls) if f.default is not MISSING}


def add_train_evaluator(sub) -> None:
    """Adds ``train evaluator``."""
    d = _defaults(EvaluatorTrainConfig)
    p = sub.add_parser(
        "evaluator",
        help="train the text-motion evaluator whose feature space scores generation",
    )
    p.add_argument("--data", required=True, metavar="DIR", help="HAOI-Lang dataset directory")
    p.add_argument("--out", required=True, metavar="EVAL", help="run directory (resumed)")
    p.add_argument(
        "--steps", type=int, default=d["steps"], help=f"optimisation steps (default {d['steps']})"
    )
    p.add_argument(
        "--batch-size",
        type=int,
        default=d["batch_size"],
        help=f"pairs per step (default {d['batch_size']})",
    )
    p.add_argument("--lr", type=float, default=d["lr"], help=f"learning rate (default {d['lr']})")
    p.add_argument("--val-every", type=int, default=d["val_every"], metavar="N")
    p.add_argument("--seed", type=int, default=d["seed"])
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default=d["device"])
    p.add_argument("--no-resume", action="store_true", help="ignore an existing checkpoint")
    add_quiet_argument(p)
    p.set_defaults(func=run_train_evaluator)


def run_train_evaluator(args: argparse.Namespace) -> int:
    """Runs ``haoi train evaluator``; prints its held-out separation as JSON."""
    from policies.evaluator.trainer import train_evaluator

    cfg = EvaluatorTrainConfig(
        data=args.data,
        out=args.out,
        steps=args.steps,
        batch_size=args.batch_size,
        lr=args.lr,
        val_every=args.val_every,
        seed=args.seed,
        device=args.device,
        progress=not args.quiet,
        resume=not args.no_resume,
    )
    res = train_evaluator(cfg)
    print(
        json.dumps(
            {
                "checkpoint": res.checkpoint,
                "step": res.step,
                "pairs_per_second": round(res.pairs_per_second, 1),
                "val": res.metrics,
            },
            indent=2,
        )
    )
    return 0


def _lm_row(text: str) -> tuple[str, str]:
    name, sep, run = text.partition("=")
    if not sep:
        return (text.rstrip("/").rsplit("/", 1)[-1] or text, text)
    if not name or not run:
        raise argparse.ArgumentTypeError(f"expected NAME=RUN or RUN, got {text!r}")
    return (name, run)


def add_eval_generation(sub) -> None:
    """Adds ``eval generation``."""
    d = _defaults(ReportConfig)
    p = sub.add_parser(
        "generation",
        help="the paper's Table 1 and Table 2: language models against baselines and Real",
    )
    p.add_argument(
        "--lm",
        nargs="+",
        type=_lm_row,
        default=[],
        metavar="[NAME=]RUN",
        help="language-model runs, one row each (NAME defaults to the folder)",
    )
    p.add_argument("--evaluator", required=True, metavar="EVAL", help="haoi train evaluator run")
    p.add_argument("--data", required=True, metavar="DIR", help="HAOI-Lang dataset directory")
    p.add_argument("--out", required=True, metavar="REPORT", help="report directory")
    p.add_argument("--tasks", nargs="+", choices=TASK_NAMES, default=list(d["tasks"]))
    p.add_argument(
        "--replications",
        type=int,
        default=d["replications"],
        help=f"replications of every figure (default {d['replications']})",
    )
    p.add_argument(
        "--sequences",
        type=int,
        default=d["sequences"],
        metavar="N",
        help="test sequences scored (default 0: the whole test split)",
    )
    p.add_argument("--mmodality-texts", type=int, default=d["mmodality_texts"], metavar="N")
    p.add_argument("--mmodality-samples", type=int, default=d["mmodality_samples"], metavar="K")
    p.add_argument(
        "--geometry-sequences",
        type=int,
        default=d["geometry_sequences"],
        metavar="N",
        help=f"motions whose volumes are computed (0: skip; default {d['geometry_sequences']})",
    )
    p.add_argument(
        "--regressor-steps",
        type=int,
        default=d["regressor_steps"],
        metavar="N",
        help="training steps of the regressor baseline (0: no regressor row)",
    )
    p.add_argument(
        "--physics-sequences",
        type=int,
        default=d["physics_sequences"],
        metavar="N",
        help="generated motions replayed with physics per row (0: skip; default "
        f"{d['physics_sequences']})",
    )
    p.add_argument(
        "--r-precision-pool",
        type=int,
        default=d["r_precision_pool"],
        metavar="N",
        help=f"texts each motion is ranked against (default {d['r_precision_pool']})",
    )
    p.add_argument(
        "--video-sequences",
        type=int,
        default=d["video_sequences"],
        metavar="N",
        help=f"test sequences in samples.mp4 (0: no video; default {d['video_sequences']})",
    )
    p.add_argument(
        "--lm-variants",
        nargs="+",
        choices=tuple(LM_VARIANTS),
        default=list(d["lm_variants"]),
        metavar="VARIANT",
        help="how each --lm run is decoded, a row each: default (as haoi generate: the "
        "decoding rules, the wrist carried with the part), greedy (the same at temperature 0), "
        "'grammar only', 'wrist as decoded', raw (default: default)",
    )
    p.add_argument("--seed", type=int, default=d["seed"])
    p.add_argument(
        "--allow-other-dataset",
        action="store_true",
        help="score a dataset the evaluator was not trained on",
    )
    p.add_argument("--device", choices=("auto", "cpu", "cuda"), default=d["device"])
    add_quiet_argument(p)
    add_overwrite_argument(p, "an existing report in REPORT")
    p.set_defaults(func=run_eval_generation)


def run_eval_generation(args: argparse.Namespace) -> int:
    """Runs ``haoi eval generation``; prints the tables."""
    import os

    from haoi_envs.cli.outputs import check_output
    from policies.evaluator.report import RESULTS_FILE, TABLE_FILE, run_report

    for name in (RESULTS_FILE, TABLE_FILE):
        check_output(os.path.join(args.out, name), overwrite=args.overwrite, what="report file")

    cfg = ReportConfig(
        evaluator=args.evaluator,
        data=args.data,
        out=args.out,
        lm_runs=tuple(args.lm),
        tasks=tuple(args.tasks),
        replications=args.replications,
        sequences=args.sequences,
        mmodality_texts=args.mmodality_texts,
        mmodality_samples=args.mmodality_samples,
        geometry_sequences=args.geometry_sequences,
        video_sequences=args.video_sequences,
        physics_sequences=args.physics_sequences,
        r_precision_pool=args.r_precision_pool,
        regressor_steps=args.regressor_steps,
        seed=args.seed,
        allow_other_dataset=args.allow_other_dataset,
        device=args.device,
        progress=not args.quiet,
        lm_variants=tuple(args.lm_variants),
    )
    run_report(cfg)
    with open(os.path.join(args.out, TABLE_FILE)) as f:
        print(f.read())
    print(os.path.join(args.out, TABLE_FILE))
    return 0
