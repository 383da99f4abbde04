"""``haoi retarget``: retarget a hand keypoint or MANO-parameter file to the ShadowHand."""

from __future__ import annotations

import argparse
import os

from haoi_envs.cli.outputs import add_overwrite_argument, check_output
from robots.retarget.config import INPUT_FRAMES


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds ``retarget IN OUT [--index i] [--split S] [--frame camera|world|wrist] [--scale S]
    [--overwrite]``."""
    p = subparsers.add_parser(
        "retarget",
        help="retarget hand keypoints (.npy/.npz), MANO-like parameters (.npz) or a dataset "
        "sequence to the ShadowHand",
        description=(
            "Fits the floating ShadowHand to a hand sequence and writes the joint trajectory, "
            "actuator targets and per-keypoint errors as .npz (robots.retarget.result). IN is a "
            "file, or a HAOI-Lang dataset directory (haoi data build) with --index and --split "
            "choosing the sequence. An existing OUT is kept unless --overwrite is given; OUT is "
            "never one of the inputs."
        ),
    )
    p.add_argument(
        "input",
        metavar="IN",
        help=".npy (T,21,3) keypoints; .npz with 'keypoints', MANO-like 'rot','pose','trans'"
        "[,'shape'] or a dataset sequence's 'hand_rot','hand_pose','hand_trans'[,'hand_shape']; "
        "or a dataset directory (object frame: world)",
    )
    p.add_argument(
        "output", metavar="OUT", help="result .npz path (an existing file needs --overwrite)"
    )
    p.add_argument(
        "--index",
        type=int,
        default=None,
        metavar="i",
        help="with a dataset directory IN: the sequence's index within --split (default 0)",
    )
    p.add_argument(
        "--split",
        default=None,
        choices=("train", "val", "test"),
        help="with a dataset directory IN: the split --index counts in (default: all sequences, "
        "as haoi data show)",
    )
    p.add_argument(
        "--frame",
        choices=INPUT_FRAMES,
        default=None,
        help="frame of the input: world (z up), camera (x right, y down, z forward) "
        "or wrist (MANO-like hand frame); default: the config's (world)",
    )
    p.add_argument(
        "--scale",
        type=float,
        default=None,
        help="human-to-robot scale (default: calibrated from bone lengths)",
    )
    p.add_argument(
        "--config", default=None, help="RetargetConfig JSON file (the options above override it)"
    )
    add_overwrite_argument(p, "an existing OUT")
    p.set_defaults(func=run_retarget)


def run_retarget(args: argparse.Namespace) -> int:
    """Runs ``haoi retarget``; returns the exit code."""
    from pathlib import Path

    from haoi_envs.errors import InvalidArgumentError
    from robots.retarget import RetargetConfig, Retargeter
    from robots.retarget.report import error_table

    dataset = os.path.isdir(args.input)
    inputs = [args.input, args.config]
    if dataset:
        from haoi_envs.data.manifest import MANIFEST_NAME, load_manifest

        shards = load_manifest(args.input).shards  # a one-line error if it is no dataset
        inputs.append(os.path.join(args.input, MANIFEST_NAME))
        inputs += [os.path.join(args.input, s.file) for s in shards]
    elif args.index is not None or args.split is not None:
        given = "--index" if args.index is not None else "--split"
        raise InvalidArgumentError(
            f"{given} chooses a sequence of a dataset directory, but IN {args.input!r} is a "
            "file; give the dataset directory (haoi data build --out DIR) as IN"
        )
    check_output(args.output, inputs=inputs, overwrite=args.overwrite, what="result file")
    config = RetargetConfig()
    if args.config:
        path = Path(args.config)
        if not path.is_file():
            raise InvalidArgumentError(f"config file {str(path)!r} does not exist")
        config = RetargetConfig.from_json(path.read_text())
    changes: dict = {}
    if args.frame is not None:
        changes["input_frame"] = args.frame
    if args.scale is not None:
        changes["scale"] = args.scale
    config = config.replace(**changes)
    if dataset:
        from robots.retarget.inputs import load_dataset_sequence

        index = 0 if args.index is None else args.index
        keypoints, rec = load_dataset_sequence(args.input, index, args.split)
        print(
            f"sequence {index} of {args.split or 'all'}: {rec.category} {rec.instance} "
            f"({rec.variant}), {rec.task}, {rec.num_frames} frames: {rec.caption}"
        )
        result = Retargeter(config).retarget(keypoints)
    else:
        result = Retargeter(config).retarget_file(args.input)
    out = result.save(args.output)
    print(error_table(result))
    print(f"wrote {out}")
    return 0
