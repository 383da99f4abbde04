"""``haoi retarget``: retarget a hand keypoint or MANO-parameter file to the ShadowHand."""

from __future__ import annotations

import argparse
import os

from haoi_envs.cli.outputs import add_overwrite_argument, check_output
from robots.retarget.config import INPUT_FRAMES, MODES


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds ``retarget IN OUT [--index i] [--split S] [--object] [--mode keypoints|object]
    [--frame camera|world|wrist] [--scale S] [--config F] [--overwrite]``."""
    p = subparsers.add_parser(
        "retarget",
        help="retarget hand keypoints (.npy/.npz), MANO-like parameters (.npz) or a dataset "
        "sequence to the ShadowHand",
        description=(
            "Fits the floating ShadowHand to a hand sequence and writes the joint trajectory, "
            "actuator targets and per-keypoint errors as .npz (robots.retarget.result). IN is a "
            "file, or a HAOI-Lang dataset directory (haoi data build) with --index and --split "
            "choosing the sequence. With --object (or --mode object) a dataset sequence is "
            "retargeted as the demos builder and benchmarks/bench_transfer.py do: in its "
            "object's ShadowHand scene (the object's geoms are collision limits), at scale 1 "
            "unless --scale is given; --mode object also poses the object at each frame's joint "
            "values, starts the hand where the env starts the object, and targets the human's "
            "finger contacts on the moved part (robots.retarget.object_terms). Check the result "
            "with physics: haoi replay OUT VIDEO --data IN --index i --split S --physics. An "
            "existing OUT is kept unless --overwrite is given; OUT is never one of the inputs."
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
        "--object",
        action="store_true",
        help="with a dataset directory IN: retarget in the sequence's object scene (its geoms as "
        "collision limits; scale 1 unless --scale), as the demos do",
    )
    p.add_argument(
        "--mode",
        choices=MODES,
        default=None,
        help="retargeting mode: keypoints (plain, the default) or object (object-aware: needs a "
        "dataset sequence, implies --object)",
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
    elif args.index is not None or args.split is not None or args.object:
        given = (
            "--index" if args.index is not None else "--split" if args.split is not None
            else "--object"
        )  # fmt: skip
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
    if args.mode is not None:
        changes["mode"] = args.mode
    config = config.replace(**changes)
    with_object = args.object or config.mode == "object"
    if with_object and not dataset:
        raise InvalidArgumentError(
            f"--mode {config.mode} needs the sequence's object: give a dataset directory "
            "(haoi data build --out DIR) as IN with --index and --split, or --mode keypoints"
        )
    if dataset:
        from robots.retarget.inputs import load_dataset_sequence

        index = 0 if args.index is None else args.index
        keypoints, rec = load_dataset_sequence(args.input, index, args.split)
        print(
            f"sequence {index} of {args.split or 'all'}: {rec.category} {rec.instance} "
            f"({rec.variant}), {rec.task}, {rec.num_frames} frames: {rec.caption}"
        )
        if with_object:
            from robots.retarget.object_scene import object_retargeter

            if args.scale is None and config.scale is None:
                config = config.replace(scale=1.0)
            rt = object_retargeter(rec.category, rec.instance, rec.variant, config)
            result = rt.retarget(keypoints, object_q=rec.object_q, object_start=rec.start)
            print(f"retargeted in the {rec.category} scene, mode {config.mode}")
        else:
            result = Retargeter(config).retarget(keypoints)
    else:
        result = Retargeter(config).retarget_file(args.input)
    out = result.save(args.output)
    print(error_table(result))
    print(f"wrote {out}")
    return 0
