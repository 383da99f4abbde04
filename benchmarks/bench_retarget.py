"""Retargeting speed and accuracy on one core: MANO-like keypoints to the floating ShadowHand.

Three kinds of input, each retargeted as a whole sequence (warm-started, cold start on the first
frame):

1. the shared real sequence (``shared/data/real_hand``, 122 frames, camera frame), with three
   baselines run in the same process: the same retargeter run to full convergence (up to 100
   iterations per frame), a cold start on every frame (analytic wrist alignment, converged), and
   the plain-mink formulation (21 position-only ``mink.FrameTask``) with the default iteration
   budget. A frame counts as a wrong local minimum when its mean error exceeds the converged
   cold start's by more than 2 mm;
2. reachable targets: ShadowHand forward kinematics of random smooth joint trajectories (scale 1);
3. MANO-like sequences: ``haoi_envs.hand`` keypoints of smooth random grasp motions.

Times are per frame (solve loop only; the scale calibration is reported apart), best of
``--repeats`` runs for the mean, median over all frames of all runs. Errors are robot-scale
distances (metres) between the keypoint sites and the scaled targets; the real-sequence error is
also given at human scale (divided by the scale).

Targets: at most 0.5 ms/frame mean and 6 mm mean error on the real sequence, under 2 mm on
reachable targets. Reference peer (measured earlier on this machine, 621 real frames):
dex-retargeting position mode 1.2 ms/frame median (1.9 mean) for 11.0 mm mean error; 7.0 ms/frame
to converge to 7.0 mm.

Run: ``python benchmarks/bench_retarget.py [--repeats 5] [--sequences 3]``
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from haoi_envs.constants import KEYPOINT_GROUPS  # noqa: E402
from robots.retarget import RetargetConfig, Retargeter, RetargetResult  # noqa: E402
from robots.retarget.wrist_frame import wrist_frame  # noqa: E402

REAL = (
    Path(__file__).resolve().parents[1].parent
    / "shared"
    / "data"
    / "real_hand"
    / "dexmv_relocate_mustard_joints.npy"
)
"""The shared real hand sequence, beside the repository's root."""
WRONG_MINIMUM_MARGIN = 2e-3
"""A frame is in a wrong local minimum if its error exceeds the cold converged one by this (m)."""
TARGET_MS, TARGET_REAL_MM, TARGET_REACHABLE_MM = 0.5, 6.0, 2.0


def _limit_torch_threads() -> None:
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass


def timed_runs(
    rt: Retargeter, keypoints: np.ndarray, repeats: int
) -> tuple[RetargetResult, float, np.ndarray]:
    """Retargets ``repeats`` times; returns the last result, the best mean ms/frame and all
    per-frame times (ms)."""
    best, times, result = np.inf, [], None
    for _ in range(repeats):
        result = rt.retarget(keypoints)
        best = min(best, result.ms_per_frame)
        times.append(result.frame_time_s * 1e3)
    assert result is not None
    return result, best, np.concatenate(times)


def cold_per_frame(
    rt: Retargeter, keypoints: np.ndarray, scale: float
) -> tuple[np.ndarray, np.ndarray]:
    """Every frame solved from the analytic wrist alignment to convergence; (T, 21) errors (m),
    (T,) times (ms)."""
    targets = rt.scaled_targets(keypoints, scale)
    frames = wrist_frame(targets)
    errors, times = [], []
    for t, f in zip(targets, frames, strict=True):
        start = time.perf_counter()
        rt.reset()
        sol = rt.solve_frame(t, f)
        times.append(1e3 * (time.perf_counter() - start))
        errors.append(sol.error)
    return np.array(errors), np.array(times)


def error_stats(err: np.ndarray) -> str:
    e = 1e3 * err[np.isfinite(err)]
    return f"mean {e.mean():6.2f}  p95 {np.percentile(e, 95):6.2f}  max {e.max():6.2f} mm"


def group_table(err: np.ndarray) -> str:
    rows = []
    for name, idx in KEYPOINT_GROUPS.items():
        rows.append(f"    {name:<14} {error_stats(err[:, list(idx)])}")
    rows.append(f"    {'all':<14} {error_stats(err)}")
    return "\n".join(rows)


def continuity(result: RetargetResult) -> str:
    """Largest frame-to-frame step of the Shadow's joints, and of the targets."""
    dq = np.abs(np.diff(result.qpos[:, 6:], axis=0)).max(axis=1)  # (T-1,), rad
    dt = np.linalg.norm(np.diff(result.target_keypoints, axis=0), axis=2).max(axis=1)
    f = int(np.argmax(dq))
    return (
        f"max joint step {dq.max():.3f} rad (frame {f + 1}, where the targets moved up to "
        f"{1e3 * dt[f]:.1f} mm; median target motion {1e3 * np.median(dt):.1f} mm/frame)"
    )


def row(name: str, result: RetargetResult, best_ms: float, times: np.ndarray) -> str:
    return (
        f"  {name:<34} {best_ms:6.3f} ms/frame mean, {np.median(times):6.3f} median, "
        f"{result.iterations.mean():5.2f} it/frame | {error_stats(result.valid_errors())}"
    )


def bench_real(repeats: int) -> dict[str, float]:
    print(f"\n[1] real sequence {REAL.name}")
    keypoints = np.load(REAL)
    base = RetargetConfig(input_frame="camera")
    rt = Retargeter(base)
    result, best, times = timed_runs(rt, keypoints, repeats)
    print(
        f"  {len(keypoints)} frames, scale {result.scale:.3f} (bone-length calibration "
        f"{1e3 * result.calibration_time_s:.2f} ms)"
    )
    print(row("warm start, adaptive (default)", result, best, times))
    full = Retargeter(base.replace(max_iters=100, step_tol=1e-6))
    r_full, best_full, t_full = timed_runs(full, keypoints, 1)
    print(row("baseline: full convergence", r_full, best_full, t_full))
    obj_mode = Retargeter(base.replace(mode="object"))
    r_obj, best_obj, t_obj = timed_runs(obj_mode, keypoints, repeats)
    print(row("mode object (no object: = plain)", r_obj, best_obj, t_obj))
    same = np.array_equal(r_obj.qpos, result.qpos)
    print(f"  object mode vs default: same joints {same}, time ratio {best_obj / best:.2f}x")
    frames_rt = Retargeter(base.replace(keypoint_task="frame_tasks"))
    r_ft, best_ft, t_ft = timed_runs(frames_rt, keypoints, max(1, repeats // 2))
    print(row("baseline: 21 mink FrameTasks", r_ft, best_ft, t_ft))
    cold = Retargeter(base.replace(init_iters=100, step_tol=1e-6))
    world = np.asarray(result.target_keypoints)  # already scaled: solve with scale 1
    e_cold, t_cold = cold_per_frame(cold, world, 1.0)
    print(
        f"  {'baseline: cold start every frame':<34} {t_cold.mean():6.3f} ms/frame mean, "
        f"{np.median(t_cold):6.3f} median,  converged | {error_stats(e_cold)}"
    )
    print(
        f"  speed-up vs full convergence {best_full / best:.1f}x, vs cold start "
        f"{t_cold.mean() / best:.1f}x, vs FrameTasks {best_ft / best:.1f}x; error ratio vs "
        f"full convergence {result.valid_errors().mean() / r_full.valid_errors().mean():.3f}"
    )
    err = result.keypoint_error
    wrong = np.flatnonzero(err.mean(1) > e_cold.mean(1) + WRONG_MINIMUM_MARGIN)
    print(
        f"  wrong local minima (frame error > cold converged + 2 mm): {len(wrong)} "
        f"{wrong.tolist()[:10]}"
    )
    print(f"  thumb tip error max {1e3 * err[:, 4].max():.2f} mm; {continuity(result)}")
    human = err / result.scale
    print(f"  human-scale error (/ scale): {error_stats(human)}")
    print("  per group (robot scale):")
    print(group_table(err))
    return {
        "ms": best,
        "median_ms": float(np.median(times)),
        "mm": 1e3 * err.mean(),
        "wrong": len(wrong),
    }


def _smooth_noise(rng: np.random.Generator, frames: int, dims: int, waves: int = 3) -> np.ndarray:
    """(T, dims) smooth signals in [-1, 1]: sums of low-frequency sines."""
    t = np.linspace(0, 1, frames)[:, None, None]
    freq = rng.uniform(0.3, 1.5, (1, dims, waves))
    phase = rng.uniform(0, 2 * np.pi, (1, dims, waves))
    amp = rng.uniform(0.5, 1.0, (1, dims, waves))
    s = (amp * np.sin(2 * np.pi * freq * t + phase)).sum(-1)
    return s / np.abs(s).max(axis=0, keepdims=True)


def shadow_trajectory(rt: Retargeter, frames: int, rng: np.random.Generator) -> np.ndarray:
    """(T, 21, 3) keypoint sites of a random smooth ShadowHand joint trajectory."""
    m = rt.model
    jid = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, n) for n in rt.names.joint_names]
    lo, hi = m.jnt_range[jid].T.copy()
    lo[:6] = [-0.1, -0.1, 0.2, -0.6, -0.6, -0.6]
    hi[:6] = [0.1, 0.1, 0.4, 0.6, 0.6, 0.6]
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    q = mid + 0.9 * half * _smooth_noise(rng, frames, 30)
    names = list(rt.names.joint_names)
    for f in ("FF", "MF", "RF", "LF"):  # the distal joint follows the middle one (tendon)
        j1, j0 = names.index(f"{rt.names.prefix}{f}J1"), names.index(f"{rt.names.prefix}{f}J0")
        q[:, j0] = np.clip(0.00805 / 0.00705 * q[:, j1], 0.0, 1.571)
    return rt.keypoints_of(q)


def bench_reachable(repeats: int, sequences: int, frames: int) -> dict[str, float]:
    print(
        f"\n[2] reachable targets: ShadowHand FK of {sequences} random smooth joint "
        f"trajectories x {frames} frames, scale 1"
    )
    rt = Retargeter(RetargetConfig(scale=1.0))
    rng = np.random.default_rng(0)
    errs, means, times = [], [], []
    for _ in range(sequences):
        kp = shadow_trajectory(rt, frames, rng)
        result, best, t = timed_runs(rt, kp, repeats)
        errs.append(result.valid_errors())
        means.append(best)
        times.append(t)
    err = np.concatenate(errs)
    print(
        f"  {np.mean(means):6.3f} ms/frame mean, {np.median(np.concatenate(times)):6.3f} "
        f"median | {error_stats(err)}"
    )
    print(group_table(err))
    return {"ms": float(np.mean(means)), "mm": 1e3 * err.mean()}


def mano_grasp(frames: int, rng: np.random.Generator) -> np.ndarray:
    """(T, 21, 3) keypoints of a smooth random grasp: open hand -> grasp -> open, moving."""
    from haoi_envs.hand import HINGE_LIMITS, HINGE_NAMES, forward_numpy, hinges_to_pose

    lo, hi = HINGE_LIMITS.T
    flex = np.array(["flex" in n for n in HINGE_NAMES])
    open_pose = np.where(flex, np.clip(0.0, lo, hi), 0.0) + rng.uniform(-0.05, 0.05, 21)
    grasp = lo + rng.uniform(0.3, 0.8, 21) * (hi - lo)
    grasp[~flex] = (lo + rng.uniform(0.35, 0.65, 21) * (hi - lo))[~flex]
    t = np.linspace(0, 1, frames)[:, None]
    s = np.sin(np.pi * t) ** 2  # 0 -> 1 -> 0
    hinges = np.clip(open_pose + s * (grasp - open_pose), lo, hi)
    pose = hinges_to_pose(hinges)
    rot = rng.uniform(-0.6, 0.6, 3) + 0.4 * _smooth_noise(rng, frames, 3)
    trans = np.array([0.0, 0.0, 0.3]) + 0.08 * _smooth_noise(rng, frames, 3)
    shape = rng.normal(0.0, 0.5, 10)
    return forward_numpy(rot, pose, trans, shape)["keypoints"]


def bench_mano(repeats: int, sequences: int, frames: int) -> dict[str, float] | None:
    print(
        f"\n[3] MANO-like sequences: {sequences} smooth random grasps x {frames} frames "
        f"(haoi_envs.hand), calibrated scale"
    )
    try:
        import haoi_envs.hand  # noqa: F401
    except ImportError as exc:
        print(f"  skipped: haoi_envs.hand unavailable ({exc})")
        return None
    rt = Retargeter(RetargetConfig())
    rng = np.random.default_rng(1)
    errs, means, times, scales, wrong = [], [], [], [], 0
    cold = Retargeter(RetargetConfig(init_iters=100, step_tol=1e-6))
    for _ in range(sequences):
        kp = mano_grasp(frames, rng)
        result, best, t = timed_runs(rt, kp, repeats)
        e_cold, _ = cold_per_frame(cold, result.target_keypoints, 1.0)
        wrong += int((result.keypoint_error.mean(1) > e_cold.mean(1) + WRONG_MINIMUM_MARGIN).sum())
        errs.append(result.valid_errors())
        means.append(best)
        times.append(t)
        scales.append(result.scale)
    err = np.concatenate(errs)
    print(
        f"  scales {np.round(scales, 3).tolist()}; {np.mean(means):6.3f} ms/frame mean, "
        f"{np.median(np.concatenate(times)):6.3f} median | {error_stats(err)}; wrong local "
        f"minima {wrong}"
    )
    print(group_table(err))
    return {"ms": float(np.mean(means)), "mm": 1e3 * err.mean()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="timed runs per sequence")
    parser.add_argument("--sequences", type=int, default=3, help="synthetic sequences per kind")
    parser.add_argument("--frames", type=int, default=120, help="frames per synthetic sequence")
    args = parser.parse_args()
    _limit_torch_threads()
    print("bench_retarget: one core (OMP/BLAS/torch threads = 1), mink + daqp")
    real = bench_real(args.repeats) if REAL.exists() else None
    if real is None:
        print(f"\n[1] real sequence skipped: {REAL} absent")
    reach = bench_reachable(args.repeats, args.sequences, args.frames)
    mano = bench_mano(args.repeats, args.sequences, args.frames)
    print("\nsummary against the targets")
    if real is not None:
        print(
            f"  real: {real['ms']:.3f} ms/frame mean (target <= {TARGET_MS}): "
            f"{'PASS' if real['ms'] <= TARGET_MS else 'FAIL'}; median {real['median_ms']:.3f}"
        )
        print(
            f"  real: {real['mm']:.2f} mm mean error (target <= {TARGET_REAL_MM}): "
            f"{'PASS' if real['mm'] <= TARGET_REAL_MM else 'FAIL'}; wrong minima "
            f"{real['wrong']}"
        )
    print(
        f"  reachable: {reach['mm']:.3f} mm mean error (target < {TARGET_REACHABLE_MM}): "
        f"{'PASS' if reach['mm'] < TARGET_REACHABLE_MM else 'FAIL'}; {reach['ms']:.3f} ms/frame"
    )
    if mano is not None:
        print(f"  MANO-like: {mano['mm']:.2f} mm mean error, {mano['ms']:.3f} ms/frame")
    print(
        "  peer (earlier, same machine, 621 real frames): dex-retargeting 1.2 ms median / "
        "1.9 mean for 11.0 mm; 7.0 ms/frame for 7.0 mm converged"
    )


if __name__ == "__main__":
    main()
