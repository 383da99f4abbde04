"""``haoi demo``: from a typed instruction to a ShadowHand moving the object (shipped models).

Runs the stages of :mod:`haoi_envs.demo_stages` (propose, transfer, policy; each contributed by
its package through an entry point), then writes the side-by-side video and the metrics::

    OUT/demo.mp4        the instruction as a title over three labelled panels
    OUT/metrics.json    each panel's success, the joint reached, penetration, retargeting error
    OUT/generated.npz, OUT/retargeted.npz, OUT/episode.json   what the stages passed on
"""

from __future__ import annotations

import argparse
import json
import os
import time

from haoi_envs.cli.outputs import (
    add_overwrite_argument,
    add_quiet_argument,
    check_output,
    make_dirs,
)
from haoi_envs.constants import CATEGORIES
from haoi_envs.demo_stages import (
    EPISODE_FILE,
    GENERATED_FILE,
    METRICS_FILE,
    RETARGETED_FILE,
    STAGES,
    VIDEO_FILE,
    DemoRequest,
)

DEFAULT_INSTRUCTION = "Open the laptop's screen to 90 degrees."


def register(subparsers) -> None:
    """Adds ``demo``."""
    p = subparsers.add_parser(
        "demo",
        help="an instruction to a ShadowHand moving a held-out object (shipped models)",
        description="Proposes MANO-like sequences for the object with the shipped tokenizer and "
        "language model, keeps the first that reaches the instructed joint target under "
        "physics, retargets it to the ShadowHand and replays it with physics, runs the shipped "
        "imitation policy on the same episode, and writes a labelled side-by-side video and "
        "the metrics. No training, no download.",
    )
    p.add_argument(
        "instruction",
        nargs="?",
        default=DEFAULT_INSTRUCTION,
        help=f"what to do (default: {DEFAULT_INSTRUCTION!r})",
    )
    p.add_argument(
        "--category",
        choices=CATEGORIES,
        default=None,
        help="object category (default: read from the instruction)",
    )
    p.add_argument(
        "--instance",
        type=int,
        default=None,
        help="object instance (default: the first held-out one)",
    )
    p.add_argument("--variant", default=None, help="object variant (cabinet: door or drawer)")
    p.add_argument("--seed", type=int, default=0, help="seed of the proposals")
    p.add_argument(
        "--proposals",
        type=int,
        default=DemoRequest.proposals,
        help="sequences proposed before giving up on the physics check "
        f"(default {DemoRequest.proposals})",
    )
    p.add_argument("--size", type=int, default=320, help="panel width and height, pixels")
    p.add_argument("--fps", type=float, default=25.0, help="video frames per second")
    p.add_argument("--speed", type=float, default=0.5, help="playback speed (default half)")
    p.add_argument(
        "--models",
        default=None,
        metavar="DIR",
        help="a models folder ('haoi models pack'; default: the shipped one)",
    )
    p.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    add_quiet_argument(p)
    add_overwrite_argument(p, "an earlier demo's files in the folder")
    p.set_defaults(func=cmd_demo)


def cmd_demo(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from haoi_envs.demo_stages import compose_panels, load_stage
    from haoi_envs.errors import InvalidArgumentError
    from haoi_envs.video import write_video

    if args.proposals < 1:
        raise InvalidArgumentError(f"--proposals must be at least 1, got {args.proposals}")
    if args.size < 64:
        raise InvalidArgumentError(f"--size must be at least 64 pixels, got {args.size}")
    if not (args.speed > 0 and args.fps > 0):
        raise InvalidArgumentError("--speed and --fps must be positive")
    for name in (VIDEO_FILE, METRICS_FILE, GENERATED_FILE, RETARGETED_FILE, EPISODE_FILE):
        check_output(os.path.join(args.out, name), overwrite=args.overwrite, what="demo file")
    stages = [load_stage(s) for s in STAGES]
    make_dirs(args.out, "output folder")
    req = DemoRequest(
        instruction=args.instruction,
        out=args.out,
        category=args.category,
        instance=args.instance,
        variant=args.variant,
        seed=args.seed,
        proposals=args.proposals,
        size=args.size,
        models=args.models,
    )
    t0 = time.perf_counter()
    results, seconds = [], {}
    bar = tqdm(total=len(STAGES) + 1, desc="demo", unit="stage", disable=args.quiet)
    for name, stage in zip(STAGES, stages, strict=True):
        bar.set_postfix_str(name)
        t = time.perf_counter()
        results.append(stage(req))
        seconds[name] = round(time.perf_counter() - t, 2)
        bar.update()
    bar.set_postfix_str("video")
    t = time.perf_counter()
    video = compose_panels(results, args.instruction, fps=args.fps, speed=args.speed)
    path = write_video(os.path.join(args.out, VIDEO_FILE), video, fps=round(args.fps))
    seconds["video"] = round(time.perf_counter() - t, 2)
    bar.update()
    bar.close()
    metrics = {
        "instruction": args.instruction,
        "seed": args.seed,
        "panels": {
            name: {"title": r.title, **r.metrics, "note": r.note}
            for name, r in zip(STAGES, results, strict=True)
        },
        "seconds": {**seconds, "total": round(time.perf_counter() - t0, 2)},
        "video": os.path.basename(path),
    }
    from haoi_envs.data.shard import atomic_write_json

    atomic_write_json(os.path.join(args.out, METRICS_FILE), metrics)
    print(_table(metrics))
    print(path)
    return 0


def _table(metrics: dict) -> str:
    p = metrics["panels"]
    g = p["propose"]
    unit = g.get("unit", "")
    lines = [
        f"{metrics['instruction']}  ({g['category']} instance {g['instance']}, joint "
        f"{g['joint']}: {g['start']:.0f} -> {g['target']:.0f} {unit})",
        f"{'panel':<32}{'success':>8}{'reached':>10}  details",
    ]
    for name, r in p.items():
        ok = "-" if r.get("success") is None else ("yes" if r["success"] else "no")
        reached = f"{r['reached']:.1f} {unit}" if "reached" in r else "-"
        if name == "propose":
            det = (
                f"{r['proposals_passed']}/{r['proposals_checked']} proposals passed physics; "
                f"penetration {r['penetration_mm']:.1f} mm"
            )
        elif name == "transfer":
            det = f"retargeting error {r['retarget_error_mm']:.1f} mm; {r['steps']} steps"
        else:
            det = f"{r['steps']} steps" if "steps" in r else r.get("note", "")
        lines.append(f"{r['title']:<32}{ok:>8}{reached:>10}  {det}")
    lines.append(f"total {metrics['seconds']['total']:.1f} s " + json.dumps(metrics["seconds"]))
    return "\n".join(lines)
