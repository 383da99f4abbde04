"""The whole robot chain on one laptop: MANO-like sequences -> ShadowHand -> physics replay.

1. Synthesise a few physics-validated MANO-like sequences on a laptop (``haoi data build``).
2. Retarget each to the ShadowHand with mink, in the object's frame (scale 1, so the fingers
   land where the human hand's did).
3. Replay each with physics: the ShadowHand's actuators track the retargeted targets on the real
   laptop, which moves only through contact; report whether the lid followed the source.
4. Render one sequence, the MANO-like source beside the ShadowHand, to a GIF or MP4.

Run: ``python examples/shadow_opens_laptop.py --out out/shadow_laptop``
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from haoi_envs.data.build import BuildConfig, build_dataset
from haoi_envs.data.dataset import HaoiLangDataset
from haoi_envs.hand import params_to_qpos
from haoi_envs.objects import make_object
from robots.replay import physics_replay, render_retargeted
from robots.retarget import RetargetConfig, Retargeter
from robots.shadow.model import build_shadow_scene


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", default="out/shadow_laptop")
    p.add_argument("--grasps", type=int, default=12, help="MANO-like attempts to synthesise")
    p.add_argument("--video", default="laptop.gif", help="file name of the video (.gif or .mp4)")
    p.add_argument("--size", type=int, default=320)
    args = p.parse_args(argv)

    data_dir = os.path.join(args.out, "data")
    build_dataset(
        BuildConfig(out=data_dir, categories=("laptop",), instances_per_category=1,
                    grasps_per_instance=args.grasps, workers=1, seed=0),
        progress=False,
    )  # fmt: skip
    ds = HaoiLangDataset(data_dir, split=None)
    obj = make_object("laptop", 0)
    model, names = build_shadow_scene([obj.to_mjcf(prefix="obj/")])
    retargeter = Retargeter(RetargetConfig(scale=1.0), model=model, names=names)
    followed, best = 0, None
    for i in range(len(ds)):
        item = ds[i]
        params = [
            item[k].numpy().astype(np.float64) for k in ("hand_rot", "hand_pose", "hand_trans")
        ]
        result = retargeter.retarget_mano(*params, item["hand_shape"].numpy())
        source_q = item["object_q"].numpy().astype(np.float64)
        report = physics_replay(result, "laptop", source_q, frame_dt=float(item["timestep"]))
        followed += report.followed
        err_mm = 1e3 * float(np.nanmean(result.keypoint_error))
        print(f"[{i}] {item['task']:<5} keypoint error {err_mm:.1f} mm | {report.summary()}")
        span = abs(source_q[-1, 0] - source_q[0, 0])
        if report.followed and item["task"] == "open" and (best is None or span > best[0]):
            best = (span, item, result, params)
    print(f"the ShadowHand moved the lid as the source did in {followed} of {len(ds)} sequences")
    if best is not None:
        _, item, result, (rot, pose, trans) = best
        source_qpos = params_to_qpos(rot, trans, pose)
        video = render_retargeted(
            result, os.path.join(args.out, args.video), obj=obj,
            object_q=item["object_q"].numpy().astype(np.float64), source_qpos=source_qpos,
            size=args.size, fps=1.0 / float(item["timestep"]), progress=False,
        )  # fmt: skip
        print(f"video of the longest followed opening: {video}")


if __name__ == "__main__":
    main()
