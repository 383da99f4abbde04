"""``haoi demos build``: ShadowHand demonstrations from dataset sequences, as Minari datasets."""

from __future__ import annotations

import argparse
import functools

from haoi_envs.cli.outputs import add_quiet_argument
from haoi_envs.config import field_default
from haoi_envs.constants import CATEGORIES
from haoi_envs.data.schema import SPLITS
from robots.demos.config import OBS_MODES, DemoBuildConfig
from robots.retarget.config import MODES


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds ``demos build --data DIR --categories ... --split S --out DEMOS [--workers N]
    [--limit N]``."""
    p = subparsers.add_parser(
        "demos",
        help="build ShadowHand demonstrations (Minari datasets) from dataset sequences",
        description="Demonstrations for imitation learning (robots.demos; layout: "
        "haoi_envs.demo_format).",
    )
    sub = p.add_subparsers(dest="demos_command", required=True, metavar="COMMAND")
    b = sub.add_parser(
        "build",
        help="retarget, track with physics, keep the demos where the object followed",
        description=(
            "Retargets each sequence of a split to the ShadowHand, tracks it in "
            "haoi_envs/<Category>-Shadow-v0 and keeps it when the instructed joint target is "
            "reached. Resumable: sequences already done in OUT are skipped. Prints the rate in "
            "demos/min and the kept fraction per category."
        ),
    )
    b.add_argument("--data", default=None, help="HAOI-Lang dataset directory")
    b.add_argument(
        "--generated",
        default=None,
        metavar="GENDIR",
        help="generated sequences (.npz with task, start and goal) instead of the dataset's",
    )
    b.add_argument("--categories", nargs="+", default=["laptop"], choices=CATEGORIES)
    b.add_argument("--split", default="train", choices=SPLITS)
    b.add_argument("--out", required=True, help="demos root directory (DEMOS)")
    d = functools.partial(field_default, DemoBuildConfig)
    b.add_argument("--workers", type=int, default=d("workers"), help="worker processes")
    b.add_argument("--limit", type=int, default=d("limit"),
                   help="at most N sequences per category")  # fmt: skip
    b.add_argument("--squeeze", type=float, default=d("squeeze"),
                   help="extra finger flexion on the targets, rad")  # fmt: skip
    b.add_argument("--hold-steps", type=int, default=d("hold_steps"),
                   help="steps the last frame is held")  # fmt: skip
    b.add_argument("--overshoot", type=float, default=d("overshoot"),
                   help="after the last frame the hand goes on with the part past the goal by "
                   "this fraction of the task's motion while the part lags (0: hold)")  # fmt: skip
    b.add_argument("--noise", type=float, default=d("noise"),
                   help="std of Gaussian noise on the executed actions (DART; the stored "
                   "actions stay the expert's), action units; default 0")  # fmt: skip
    b.add_argument("--obs-mode", choices=OBS_MODES, default=d("obs_mode"),
                   help="the env's observation mode stored in the demos: state (a flat vector) "
                   "or state+points (a dict: the state and the object's labelled point "
                   "cloud)")  # fmt: skip
    b.add_argument("--num-points", type=int, default=d("num_points"),
                   help="points of the point cloud with --obs-mode state+points")  # fmt: skip
    b.add_argument("--retarget-mode", choices=MODES, default=d("retarget_mode"),
                   help="retargeting mode: object (default; the object posed per frame, "
                   "contact targets) or keypoints (keypoints alone)")  # fmt: skip
    b.add_argument("--refine", type=int, default=d("refine"),
                   help="object mode: how many other retargeting settings a sequence the "
                   "physics lost is retargeted and tracked again with, in turn, until the "
                   "object follows (0: none; default all %(default)s)")  # fmt: skip
    add_quiet_argument(b)
    b.set_defaults(func=run_build)


def run_build(args: argparse.Namespace) -> int:
    """Runs ``haoi demos build``; returns the exit code."""
    from haoi_envs.errors import InvalidArgumentError
    from robots.demos import DemoBuildConfig, build_demos

    if (args.data is None) == (args.generated is None):
        raise InvalidArgumentError(
            "give exactly one source: --data DIR (a HAOI-Lang dataset) or --generated GENDIR"
        )
    config = DemoBuildConfig(
        data=args.data or "", out=args.out, categories=tuple(args.categories), split=args.split,
        limit=args.limit, workers=args.workers, squeeze=args.squeeze, hold_steps=args.hold_steps,
        generated=args.generated, retarget_mode=args.retarget_mode, overshoot=args.overshoot,
        obs_mode=args.obs_mode, num_points=args.num_points, noise=args.noise,
        refine=args.refine,
    )  # fmt: skip
    summary = build_demos(config, progress=not args.quiet)
    print("\n".join(summary.lines()))
    return 0
