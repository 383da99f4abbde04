"""``haoi replay``: render a retargeted ShadowHand sequence, and replay it with physics."""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from haoi_envs.cli.outputs import add_overwrite_argument, check_output
from haoi_envs.constants import CATEGORIES
from haoi_envs.mjcf import OBJECT_PREFIX


def register(subparsers) -> None:
    """Adds ``replay``."""
    p = subparsers.add_parser(
        "replay",
        help="render a retargeted sequence to MP4/GIF; optionally replay it with physics",
        description=(
            "Renders a retargeting result (haoi retarget) to a video, with its object; with "
            "--physics also replays it on the real object (the ShadowHand env's position "
            "actuators follow the retargeted targets, the object moves only through contact) and "
            "reports whether the object followed the source's joint motion. --data DIR --index i "
            "[--split S] takes the object, its joint values per frame, the start state and the "
            "frame rate from the dataset sequence the result was retargeted from (haoi retarget "
            "DIR --index i --split S OUT --mode object), instead of --category/--instance/"
            "--variant/--object-q/--fps; --expert then tracks the result in the env with the "
            "demos' tracking expert (the check of haoi demos build and "
            "benchmarks/bench_transfer.py) and films that physics."
        ),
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
    p.add_argument(
        "--data", default=None, help="HAOI-Lang dataset directory of the retargeted sequence"
    )
    p.add_argument(
        "--index", type=int, default=None, help="with --data: the sequence's index in --split"
    )
    p.add_argument(
        "--split", default=None, choices=("train", "val", "test"), help="with --data: the split"
    )
    p.add_argument("--physics", action="store_true", help="also replay with physics on the object")
    p.add_argument(
        "--expert",
        action="store_true",
        help="with --data: instead track the result in the ShadowHand env with the demos' tracking "
        "expert (as haoi demos build and benchmarks/bench_transfer.py), report the env's success "
        "and write the video of that physics",
    )
    p.add_argument(
        "--policy",
        default=None,
        metavar="RUN",
        help="with --data: instead run the imitation policy of RUN (haoi imitate) on the "
        "sequence's task from its first retargeted frame, report the env's success and write "
        "the video of that episode",
    )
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
    start = None
    if args.data is not None:
        _from_dataset(args)
        start = args.start
    elif args.index is not None or args.split is not None:
        from haoi_envs.errors import InvalidArgumentError

        raise InvalidArgumentError("--index and --split choose a sequence of --data DIR")
    if args.category is not None:
        from haoi_envs.objects import make_object

        obj = make_object(args.category, args.instance, variant=args.variant)
    object_q = args.object_q_array if args.data is not None else None
    if args.object_q:
        object_q = np.load(args.object_q)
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
    if args.expert or args.policy:
        from haoi_envs.errors import InvalidArgumentError

        flag = "--expert" if args.expert else "--policy"
        if args.data is None:
            raise InvalidArgumentError(
                f"{flag} runs a dataset sequence's task: give --data DIR --index i"
            )
        if args.expert and args.policy:
            raise InvalidArgumentError("--expert and --policy each film one episode: give one")
        print(_track(args, result) if args.expert else _run_policy(args, result))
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
            frame_dt=1.0 / args.fps, start=start,
        )  # fmt: skip
        print(report.summary())
    print(path)
    return 0


def _track(args: argparse.Namespace, result) -> str:
    """Tracks ``result`` in the sequence's ShadowHand env with the demos' tracking expert
    (``robots.demos.builder.track_sequence``, the expert's squeeze of the result's mode), films
    it to ``args.out`` and returns a summary line."""
    import dataclasses
    import json
    import os

    from haoi_envs.video import write_video
    from robots.demos.builder import track_sequence
    from robots.demos.config import DemoBuildConfig, tracking_squeeze

    class _Retargeted:  # track_sequence's retargeter: the result as it is
        def retarget_mano(self, *_args, **_kwargs):
            return result

    mode = json.loads(result.config_json).get("mode", "keypoints")
    config = DemoBuildConfig(
        data=args.data, out=os.devnull, categories=(args.category,), split=args.split or "test"
    )
    config = dataclasses.replace(
        config, squeeze=tracking_squeeze(args.category, mode, config.squeeze)
    )
    film = _Film(args.size, result)
    try:
        ep = track_sequence(
            args.record, args.index or 0, config.split, config, retargeter=_Retargeted(),
            on_step=film,
        )  # fmt: skip
    finally:
        film.close()
    path = write_video(args.out, film.frames, fps=25.0)
    kept = ep["spec"].kept
    return (
        f"tracking expert ({mode} mode, squeeze {config.squeeze:g} rad): {len(ep['actions'])} "
        f"steps, joint error {ep['spec'].extra['joint_error']:.3f}: "
        + ("FOLLOWED (the env reports success)" if kept else f"DID NOT FOLLOW ({ep['reason']})")
        + f"\n{path}"
    )


class _Film:
    """``on_step`` callback: renders the env at every step; the camera frames the object at the
    first step and the retargeted hand's keypoints."""

    def __init__(self, size: int, result):
        self.size, self.result = size, result
        self.frames: list[np.ndarray] = []
        self._view: Any = None  # a haoi_envs.envs.env_view.EnvView, made on the first step

    def __call__(self, env) -> None:
        from haoi_envs.envs.env_view import EnvView

        u = env.unwrapped
        if self._view is None:  # the framing is fixed at the first step
            self._view = EnvView(u.model, self.size, self.size, zoom=0.9)
            self._bounds = u.obj.bounds(u.scene.object_q(u.data))
        hand = self.result.robot_keypoints.reshape(-1, 3)
        self.frames.append(self._view.frame(u.data, self._bounds, hand))

    def close(self) -> None:
        if self._view is not None:
            self._view.close()
            self._view = None


def _run_policy(args: argparse.Namespace, result) -> str:
    """Runs the imitation policy of ``args.policy`` on the sequence's episode (its start, goal
    and first retargeted hand configuration, the step budget the tracking expert would get),
    films it to ``args.out`` and returns a summary line. The policy is reached through the
    ``haoi.policy_runners`` entry point (``policies.imitation``)."""
    import os
    from importlib.metadata import entry_points

    from haoi_envs import demo_format as fmt
    from haoi_envs.errors import HaoiError
    from haoi_envs.video import write_video
    from robots.demos.builder import episode_spec, expert_reference
    from robots.demos.config import DemoBuildConfig

    runners = {e.name: e for e in entry_points(group="haoi.policy_runners")}
    if "imitation" not in runners:
        raise HaoiError(
            "no policy runner is installed (entry point group haoi.policy_runners); reinstall "
            "haoi with `pip install -e .`"
        )
    config = DemoBuildConfig(
        data=args.data, out=os.devnull, categories=(args.category,), split=args.split or "test"
    )
    spec = episode_spec(args.record, args.index or 0, config.split, config, result.qpos[0])
    env = fmt.make_env(spec)
    try:
        dt = float(args.record["timestep"])
        ref = expert_reference(env.unwrapped, result.qpos, dt, spec, config)
    finally:
        env.close()
    spec = spec.replace(max_steps=len(ref) + config.hold_steps)
    film = _Film(args.size, result)
    try:
        r = runners["imitation"].load()(args.policy, spec, on_step=film)
    finally:
        film.close()
    path = write_video(args.out, film.frames, fps=25.0)
    return (
        f"{r['algo']} policy {args.policy}: {r['steps']} steps, joint error "
        f"{r['joint_error']:.3f}: "
        + ("SUCCESS (the env reports success)" if r["success"] else "DID NOT REACH THE TARGET")
        + f"\n{path}"
    )


def _from_dataset(args: argparse.Namespace) -> None:
    """Fills the object options of ``args`` from ``--data/--index/--split``: ``category``,
    ``instance``, ``variant``, ``object_q_array`` (T, J), ``start`` (J,), ``fps`` and the raw
    ``record`` (``HaoiLangDataset.raw``)."""
    from haoi_envs.data.dataset import HaoiLangDataset
    from haoi_envs.errors import InvalidArgumentError

    given = [f for f in ("category", "object_q") if getattr(args, f) is not None]
    if given:
        raise InvalidArgumentError(
            f"--data takes the object from the sequence; drop --{given[0].replace('_', '-')}"
        )
    ds = HaoiLangDataset(args.data, split=args.split, verify=False)
    n, index = len(ds), 0 if args.index is None else args.index
    if not -n <= index < n:
        raise InvalidArgumentError(
            f"--index {index} is out of range: the {args.split or 'whole'} split of "
            f"{args.data!r} holds {n} sequences"
        )
    rec = ds.record(index)
    args.record = ds.raw(index)
    ds.close()
    args.category, args.instance, args.variant = rec.category, rec.instance, rec.variant
    args.object_q_array = np.asarray(rec.object_q, dtype=np.float64)
    args.start = np.asarray(rec.start, dtype=np.float64)
    args.fps = 1.0 / float(rec.timestep)
    where = f"sequence {index} of {args.split or 'all'}"
    print(f"{where}: {rec.category} {rec.instance}: {rec.caption}")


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

    model, _ = build_shadow_scene([obj.to_element(OBJECT_PREFIX)] if obj is not None else [])
    data = mujoco.MjData(model)
    adr = joint_qpos_adr(model, result.joint_names)
    obj_adr = joint_qpos_adr(model, [OBJECT_PREFIX + j.name for j in obj.joints]) if obj else None
    with mujoco.viewer.launch_passive(model, data) as v:
        for t in range(result.num_frames):
            data.qpos[adr] = result.qpos[t]
            if obj_adr is not None and object_q is not None:
                data.qpos[obj_adr] = object_q[t]
            mujoco.mj_kinematics(model, data)
            v.sync()
            time.sleep(1 / 30)
