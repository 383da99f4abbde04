"""Timings of the procedural objects, per category (and variant).

Columns (milliseconds unless noted):
  build     make a fresh instance (a new seed, so nothing is cached)
  mjcf      ``to_mjcf`` + ``mujoco.MjModel.from_xml_string`` of the composed scene
  meshes    watertight part meshes (boolean union), first call
  pc_first  ``sample_point_cloud(2048)`` first call (sampling in part frames)
  pc_new_q  the same cloud at a new joint state (one transform)
  sdf_10k   ``signed_distance`` of 10k points (numpy, analytic primitives)
  sdf_t_10k ``signed_distance_torch`` of 10k points (float32, forward only)
  tm_10k    baseline: ``trimesh.proximity.signed_distance`` on the object mesh, timed on 1k points
            and scaled to 10k
  speedup   tm_10k / sdf_10k

Run: ``python benchmarks/bench_objects.py [--repeats N]``.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
import torch
import trimesh

from haoi_envs.mjcf import compose_scene
from haoi_envs.objects import make_object, variants
from haoi_envs.objects.generators import GENERATORS


def _ms(fn, repeats: int = 1) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeats):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return 1e3 * best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3, help="best of N for the repeatable steps")
    args = ap.parse_args()
    torch.set_num_threads(1)
    make_object("laptop", seed=0).part_meshes()  # warm up imports (manifold3d, embree)
    cols = ["build", "mjcf", "meshes", "pc_first", "pc_new_q", "sdf_10k", "sdf_t_10k", "tm_10k"]
    print(f"{'object':<22}" + "".join(f"{c:>10}" for c in cols) + f"{'speedup':>9}")
    rng = np.random.default_rng(0)
    totals = []
    for c in GENERATORS:
        for v in variants(c):
            seed = 1000 + len(totals)
            t_build, obj = _ms(lambda c=c, v=v, s=seed: make_object(c, variant=v, seed=s))
            t_mesh, _ = _ms(obj.part_meshes)
            t_mjcf, _ = _ms(
                lambda o=obj: mujoco.MjModel.from_xml_string(compose_scene([o.to_mjcf()])),
                args.repeats,
            )
            t_pc0, _ = _ms(lambda o=obj: o.sample_point_cloud(2048, seed=7))
            q = 0.5 * obj.joint_ranges[:, 1]
            t_pc1, _ = _ms(lambda o=obj, q=q: o.sample_point_cloud(2048, q=q, seed=7), args.repeats)
            b = obj.bounds(q)
            pts = rng.uniform(b[0] - 0.02, b[1] + 0.02, (10000, 3))
            t_sdf, _ = _ms(lambda o=obj, p=pts, q=q: o.signed_distance(p, q), args.repeats)
            tp = torch.as_tensor(pts, dtype=torch.float32)
            poses = torch.as_tensor(obj.part_poses(q), dtype=torch.float32)
            with torch.no_grad():
                t_sdft, _ = _ms(
                    lambda o=obj, x=tp, t=poses: o.signed_distance_torch(x, t), args.repeats
                )
            mesh = obj.mesh(q)
            t_tm, _ = _ms(lambda m=mesh, p=pts[:1000]: trimesh.proximity.signed_distance(m, p))
            t_tm *= 10
            row = [t_build, t_mjcf, t_mesh, t_pc0, t_pc1, t_sdf, t_sdft, t_tm]
            totals.append(row)
            print(
                f"{obj.name:<22}" + "".join(f"{x:>10.2f}" for x in row) + f"{t_tm / t_sdf:>8.0f}x"
            )
    mean = np.mean(totals, axis=0)
    print(f"{'mean':<22}" + "".join(f"{x:>10.2f}" for x in mean) + f"{mean[-1] / mean[5]:>8.0f}x")
    print(
        f"signed_distance throughput: {10000 / (mean[5] / 1e3) / 1e6:.2f} M points/s (numpy), "
        f"{10000 / (mean[6] / 1e3) / 1e6:.2f} M points/s (torch, 1 thread)"
    )


if __name__ == "__main__":
    main()
