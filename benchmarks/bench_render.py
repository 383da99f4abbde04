"""Render speed of the ShadowHand scene at 480x480, offscreen (``MUJOCO_GL=egl`` on the CPU).

Prints frames/s with haoi's settings (shadows and reflections off) against MuJoCo's defaults
(shadows and reflections on) on the same model and states, in the same run.

Run: ``python benchmarks/bench_render.py [--frames 60] [--size 480]``
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np

from haoi_envs.objects import make_object
from haoi_envs.render import SceneRenderer, look_at_camera
from robots.shadow.model import build_shadow_scene


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--frames", type=int, default=60)
    p.add_argument("--size", type=int, default=480)
    args = p.parse_args()
    obj = make_object("laptop", 0)
    model, _ = build_shadow_scene([obj.to_mjcf(prefix="obj/")])
    data = mujoco.MjData(model)
    rng = np.random.default_rng(0)
    cam = look_at_camera(obj.bounds(None), zoom=1.3)
    states = [rng.uniform(-0.05, 0.05, model.nq) for _ in range(args.frames)]

    fast = SceneRenderer(model, args.size, args.size)
    base = mujoco.Renderer(model, args.size, args.size)
    results = {}
    for name, draw in (
        ("haoi (no shadows/reflections)", lambda: fast.render(data, cam)),
        ("MuJoCo defaults", lambda: (base.update_scene(data, cam), base.render())),
    ):
        draw()  # warm up
        t = time.perf_counter()
        for q in states:
            data.qpos[:] = q
            mujoco.mj_kinematics(model, data)
            draw()
        results[name] = args.frames / (time.perf_counter() - t)
    for name, fps in results.items():
        print(f"{name:<32}{fps:8.1f} frames/s at {args.size}x{args.size}")
    a, b = results.values()
    print(f"speed-up {a / b:.2f}x")


if __name__ == "__main__":
    main()
