"""``haoi retarget``: retarget a hand keypoint or MANO-parameter file to the ShadowHand."""

from __future__ import annotations

import argparse

from robots.retarget.config import INPUT_FRAMES


def register(subparsers: argparse._SubParsersAction) -> None:
    """Adds ``retarget IN OUT [--frame camera|world|wrist] [--scale S]``."""
    p = subparsers.add_parser(
        "retarget",
        help="retarget hand keypoints (.npy/.npz) or MANO-like parameters (.npz) to the ShadowHand",
        description=(
            "Fits the floating ShadowHand to a hand sequence and writes the joint trajectory, "
            "actuator targets and per-keypoint errors as .npz (robots.retarget.result)."
        ),
    )
    p.add_argument(
        "input",
        metavar="IN",
        help=".npy (T,21,3) keypoints, or .npz with "
        "'keypoints' or MANO-like 'rot','pose','trans'[,'shape']",
    )
    p.add_argument("output", metavar="OUT", help="result .npz path")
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
    p.set_defaults(func=run_retarget)


def run_retarget(args: argparse.Namespace) -> int:
    """Runs ``haoi retarget``; returns the exit code."""
    from pathlib import Path

    from haoi_envs.errors import InvalidArgumentError
    from robots.retarget import RetargetConfig, Retargeter
    from robots.retarget.report import error_table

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
    result = Retargeter(config).retarget_file(args.input)
    out = result.save(args.output)
    print(error_table(result))
    print(f"wrote {out}")
    return 0
