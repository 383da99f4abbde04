"""``haoi replay``: render a retargeted ShadowHand sequence, and replay it with physics."""

from __future__ import annotations

import argparse

import numpy as np

from haoi_envs.cli.outputs import add_overwrite_argument, check_output
from haoi_envs.constants import CATEGORIES


def register(subparsers) -> None:
    """Adds ``replay``."""
    p = subparsers.add_parser(
        "replay", help="render a retargeted sequence to MP4/GIF; optionally replay it with physics"
    )
    p.add_argument("result", help="retargeting result (.npz from `haoi retarget`)")
    p.add_argument("out", help="video file (.mp4 or .gif; an existing file needs --overwrite)")
    p.add_argument("--category", choices=CATEGORIES, default=None, help="object in the scene")
    p.add_argument("--instance", type=int, default=0)
    p.add_argument("--variant", default=None)
    p.add_argument("--object-q", default=None, help=".npy (T, J) object joint values per frame")
    p.add_argument(
        "--source", default=None, help="MANO-like source (.npz rot/pose/trans) shown beside"
    )
    p.add_argument("--physics", action="store_true", help="also replay with physics on the object")
    p.add_argument("--fps", type=float, default=30.0)
    p.add_argument("--size", type=int, default=480)
    p.add_argument(
        "--viewer", action="store_true", help="interactive mujoco.viewer (needs a display)"
    )
    add_overwrite_argument(p, "an existing video file")
    p.set_defaults(func=cmd_replay)


def cmd_replay(args: argparse.Namespace) -> int:
    from robots.replay.physics_replay import physics_replay
    from robots.replay.video import render_retargeted
    from robots.retarget.result import RetargetResult

    if not args.viewer:
        check_output(
            args.out, inputs=(args.result, args.object_q, args.source),
            overwrite=args.overwrite, what="video file",
        )  # fmt: skip
    result = RetargetResult.load(args.result)
    obj = None
    if args.category is not None:
        from haoi_envs.objects import make_object

        obj = make_object(args.category, args.instance, variant=args.variant)
    object_q = np.load(args.object_q) if args.object_q else None
    source_qpos = None
    if args.source:
        from haoi_envs.hand import params_to_qpos

        src = np.load(args.source)
        source_qpos = np.stack(
            [
                params_to_qpos(r, t, p)
                for r, t, p in zip(src["rot"], src["trans"], src["pose"], strict=True)
            ]
        )
    if args.viewer:
        _view(result, obj, object_q)
        return 0
    path = render_retargeted(
        result, args.out, obj=obj, object_q=object_q, source_qpos=source_qpos,
        size=args.size, fps=args.fps,
    )  # fmt: skip
    if args.physics:
        if obj is None or object_q is None:
            from haoi_envs.errors import InvalidArgumentError

            raise InvalidArgumentError("--physics needs --category and --object-q (the source's)")
        report = physics_replay(
            result, args.category, object_q, instance=args.instance, variant=args.variant,
            frame_dt=1.0 / args.fps,
        )  # fmt: skip
        print(report.summary())
    print(path)
    return 0


def _view(result, obj, object_q) -> None:
    import os
    import time

    import mujoco

    from haoi_envs.errors import HaoiError
    from haoi_envs.model_names import joint_qpos_adr
    from robots.shadow.model import build_shadow_scene

    if not os.environ.get("DISPLAY"):
        raise HaoiError("--viewer needs a display; without one, write a video instead")
    import mujoco.viewer

    model, _ = build_shadow_scene([obj.to_mjcf(prefix="obj/")] if obj is not None else [])
    data = mujoco.MjData(model)
    adr = joint_qpos_adr(model, result.joint_names)
    obj_adr = joint_qpos_adr(model, [f"obj/{j.name}" for j in obj.joints]) if obj else None
    with mujoco.viewer.launch_passive(model, data) as v:
        for t in range(result.num_frames):
            data.qpos[adr] = result.qpos[t]
            if obj_adr is not None and object_q is not None:
                data.qpos[obj_adr] = object_q[t]
            mujoco.mj_kinematics(model, data)
            v.sync()
            time.sleep(1 / 30)
