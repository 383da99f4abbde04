"""HAOI-Lang build and read throughput, against raw physics measured in the same run.

Numbers:

* accepted sequences per minute of the full build (``build_dataset``: worker start-up, scene
  compilation, grasp planning and fitting, physics, validation, captions, HDF5 writing), per
  category and overall, with ``--workers`` processes (default 2, the machine's cores);
* acceptance rate per category and the rejection reasons;
* bytes per stored sequence;
* reader throughput: sequences per second from ``HaoiLangDataset`` through ``collate`` into torch;
* baseline: raw ``mujoco.mj_step`` for the steps of one sequence (same scene, same run), as
  sequences per minute on the same number of cores. The ratio build/baseline is the share of the
  physics ceiling the whole pipeline reaches (rejected attempts cost physics too).

Target: >= 300 accepted sequences per minute on 2 cores, grasp fitting included.

Run: ``python benchmarks/bench_data.py [--instances 2] [--grasps 50] [--workers 2]``
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco
import numpy as np

from haoi_envs.constants import CATEGORIES
from haoi_envs.data.build import BuildConfig, build_dataset

TARGET_PER_MIN = 300.0


def physics_baseline(steps: int, repeats: int = 3) -> float:
    """Seconds of raw ``mj_step`` for ``steps`` steps of a grasped laptop scene (one core)."""
    from haoi_envs.data.grasps import plan_grasp, sample_grasp_points
    from haoi_envs.data.mounted_hand import wrist_local
    from haoi_envs.data.synthesis import SequenceSimulator
    from haoi_envs.objects import make_object

    obj = make_object("laptop", 0)
    sim = SequenceSimulator(obj, 0)
    gp = sample_grasp_points(obj, 1, seed=0)[0]
    q0 = np.array([0.3])
    plan = plan_grasp(obj, gp, "open", q0, np.random.default_rng(0))
    m, d = sim.model, sim.data
    best = np.inf
    for _ in range(repeats):
        mujoco.mj_resetData(m, d)
        sim.scene.set_object_q(d, q0)
        d.qpos[sim.wrist_adr] = wrist_local(sim.mount, plan.wrist_pos, plan.wrist_rot)
        d.ctrl[:6] = d.qpos[sim.wrist_adr]
        d.ctrl[6:] = plan.fingers_closed
        t = time.perf_counter()
        for _ in range(steps):
            mujoco.mj_step(m, d)
        best = min(best, time.perf_counter() - t)
    return best


def steps_per_sequence() -> int:
    """Physics steps of a typical attempt (grasp phases, a 1.2 s motion, the hold)."""
    from haoi_envs.data.synthesis import SynthesisConfig

    c = SynthesisConfig()
    return round((c.approach_s + c.close_s + c.settle_s + 1.2 + c.hold_s) / 0.002)


def reader_throughput(root: str, batch: int = 32) -> float:
    """Sequences per second from the dataset through ``collate``."""
    from torch.utils.data import DataLoader

    from haoi_envs.data.dataset import HaoiLangDataset, collate

    ds = HaoiLangDataset(root, split=None)
    loader = DataLoader(ds, batch_size=batch, collate_fn=collate, num_workers=0)
    t = time.perf_counter()
    n = 0
    for _ in range(2):
        for b in loader:
            n += int(b["mask"].shape[0])
    return n / (time.perf_counter() - t)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--instances", type=int, default=2, help="instances per category")
    p.add_argument("--grasps", type=int, default=50, help="grasps (attempts) per instance")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--categories", nargs="+", default=list(CATEGORIES))
    p.add_argument("--out", default=None, help="keep the dataset here (default: a temp dir)")
    args = p.parse_args()

    steps = steps_per_sequence()
    base_s = physics_baseline(steps)
    base_per_min = 60.0 / base_s * args.workers
    print(f"baseline: raw mj_step, {steps} steps per sequence: {1000 * base_s:.1f} ms "
          f"-> {base_per_min:.0f} sequences/min on {args.workers} cores")  # fmt: skip

    root = args.out or tempfile.mkdtemp(prefix="haoi_bench_")
    rows = []
    total_acc = total_att = 0
    total_wall = 0.0
    total_bytes = 0
    reasons: dict[str, int] = {}
    print(f"\n{'category':<11}{'accepted':>9}{'attempts':>9}{'rate':>7}{'per min':>9}"
          f"{'KB/seq':>8}")  # fmt: skip
    for c in args.categories:
        cfg = BuildConfig(
            out=os.path.join(root, c),
            categories=(c,),
            instances_per_category=args.instances,
            grasps_per_instance=args.grasps,
            workers=args.workers,
            seed=0,
        )
        t = time.perf_counter()
        m = build_dataset(cfg, progress=False, overwrite=True)
        wall = time.perf_counter() - t
        s = m.stats[c]
        acc, att = s["sequences"], s["attempts"]
        for r, k in s["rejected_by_reason"].items():
            reasons[r] = reasons.get(r, 0) + k
        per_min = 60.0 * acc / wall
        kb = s["bytes"] / max(acc, 1) / 1024
        rows.append((c, acc, att, per_min))
        total_acc += acc
        total_att += att
        total_wall += wall
        total_bytes += s["bytes"]
        print(f"{c:<11}{acc:>9}{att:>9}{acc / max(att, 1):>7.2f}{per_min:>9.0f}{kb:>8.1f}")
    overall = 60.0 * total_acc / total_wall
    print(f"{'total':<11}{total_acc:>9}{total_att:>9}{total_acc / max(total_att, 1):>7.2f}"
          f"{overall:>9.0f}{total_bytes / max(total_acc, 1) / 1024:>8.1f}")  # fmt: skip
    print("rejected by reason: " + ", ".join(f"{k} {v}" for k, v in reasons.items() if v))
    attempts_per_min = 60.0 * total_att / total_wall
    print(f"\nbuild: {overall:.0f} accepted sequences/min ({attempts_per_min:.0f} attempts/min) "
          f"on {args.workers} workers, {total_wall:.1f} s wall")  # fmt: skip
    print(f"ratio build attempts / raw-physics ceiling: {attempts_per_min / base_per_min:.2f}")
    verdict = "meets" if overall >= TARGET_PER_MIN else "MISSES"
    print(f"target >= {TARGET_PER_MIN:.0f} accepted/min: {verdict} "
          f"({overall / TARGET_PER_MIN:.2f}x)")  # fmt: skip

    rates = []
    for c in args.categories:
        rates.append(reader_throughput(os.path.join(root, c)))
    print(
        f"reader: {np.mean(rates):.0f} sequences/s into torch (collate, batch 32, mean over "
        "categories)"
    )
    if args.out is None:
        import shutil

        shutil.rmtree(root, ignore_errors=True)


if __name__ == "__main__":
    main()
