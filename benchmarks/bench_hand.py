"""Throughput of the MANO-like hand forward pass (CPU, float32, no autograd).

Prints hands per second at batch 1024 for keypoints only and for keypoints + the 778-vertex mesh
(one shared shape, and per-hand shapes), the ratio to the 50,000 hands/s target, and the ratio to
a naive baseline measured in the same run: SMPL/manopth-style forward kinematics with a Python
loop over the 16 joints in 4x4 matrices, then dense linear blend skinning (778 x 16 weights
blending one 3x4 matrix per vertex, applied
elementwise as manopth does).

Usage: ``python benchmarks/bench_hand.py [--batch 1024] [--repeats 30]``
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np
import torch

from haoi_envs.constants import MANO_PARENTS
from haoi_envs.geometry.rotations import axis_angle_to_matrix
from haoi_envs.hand import ManoLikeHand, hinges_to_pose
from haoi_envs.hand.hinges import HINGE_LIMITS
from haoi_envs.hand.mesh_template import (
    PALM_SLOT_BONES,
    PALM_WEIGHTS,
    PART_OF_VERTEX,
    REST_VERTICES,
    SEGMENT_SLOT_BONES,
    SEGMENT_WEIGHTS,
)

TARGET_HANDS_PER_S = 50_000.0


def _dense_weights() -> np.ndarray:
    """(778, 16) dense skin weights equal to the model's sparse ones."""
    w = np.zeros((len(REST_VERTICES), 16))
    palm = PART_OF_VERTEX == 0
    for s, b in enumerate(PALM_SLOT_BONES):
        w[palm, b] += PALM_WEIGHTS[:, s]
    for k in range(1, 16):
        idx = np.nonzero(PART_OF_VERTEX == k)[0]
        for s in range(3):
            w[idx, SEGMENT_SLOT_BONES[k - 1, s]] += SEGMENT_WEIGHTS[k - 1, :, s]
    return w


class NaiveHand:
    """Baseline: per-joint loop FK in 4x4 matrices and dense per-vertex LBS (mean shape)."""

    def __init__(self, hand: ManoLikeHand):
        self.joints = hand.rest_joints().clone()  # (16, 3)
        self.rest = torch.as_tensor(np.array(REST_VERTICES), dtype=torch.float32)
        self.weights = torch.as_tensor(_dense_weights(), dtype=torch.float32)

    def __call__(self, rot: torch.Tensor, pose: torch.Tensor, trans: torch.Tensor) -> torch.Tensor:
        n = rot.shape[0]
        r = axis_angle_to_matrix(torch.cat([rot[:, None], pose.view(n, 15, 3)], 1))
        g = []
        for k in range(16):
            local = torch.zeros(n, 4, 4)
            local[:, :3, :3] = r[:, k]
            local[:, 3, 3] = 1.0
            if k == 0:
                local[:, :3, 3] = trans
                g.append(local)
            else:
                local[:, :3, 3] = self.joints[k] - self.joints[MANO_PARENTS[k]]
                g.append(g[MANO_PARENTS[k]] @ local)
        g = torch.stack(g, 1)  # (N, 16, 4, 4)
        a = g[:, :, :3, :].clone()
        a[..., 3] -= (g[:, :, :3, :3] @ self.joints[None, :, :, None]).squeeze(-1)
        per_vertex = torch.einsum("vb,nbij->nvij", self.weights, a)  # (N, 778, 3, 4)
        return (per_vertex[..., :3] * self.rest[None, :, None, :]).sum(-1) + per_vertex[..., 3]


def _time(fn: Callable[[], object], repeats: int) -> float:
    """Median seconds per call after warm-up."""
    for _ in range(3):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--batch", type=int, default=1024)
    parser.add_argument("--repeats", type=int, default=30)
    args = parser.parse_args()
    torch.manual_seed(0)
    b = args.batch
    hand = ManoLikeHand()
    lim = torch.tensor(HINGE_LIMITS, dtype=torch.float32)
    angles = lim[:, 0] + (lim[:, 1] - lim[:, 0]) * torch.rand(b, 21)
    pose = hinges_to_pose(angles)
    rot, trans = torch.randn(b, 3), 0.3 * torch.randn(b, 3)
    shapes = torch.randn(b, 10)
    naive = NaiveHand(hand)
    with torch.inference_mode():
        err = (naive(rot, pose, trans) - hand(rot, pose, trans).vertices).abs().max().item()
        rows = {
            "keypoints only": _time(lambda: hand.keypoints(rot, pose, trans), args.repeats),
            "keypoints + mesh (shared shape)": _time(lambda: hand(rot, pose, trans), args.repeats),
            "keypoints + mesh (per-hand shapes)": _time(
                lambda: hand(rot, pose, trans, shapes), args.repeats
            ),
            "naive baseline: loop FK + dense LBS": _time(
                lambda: naive(rot, pose, trans), args.repeats
            ),
        }
    print(f"MANO-like hand forward, batch {b}, float32, {torch.get_num_threads()} threads")
    print(f"(baseline agrees with the model to {err:.2e} m)")
    base = b / rows["naive baseline: loop FK + dense LBS"]
    for name, sec in rows.items():
        rate = b / sec
        print(
            f"  {name:38s} {rate:12,.0f} hands/s  {sec * 1e3:7.2f} ms  "
            f"x{rate / TARGET_HANDS_PER_S:5.2f} of target  x{rate / base:5.2f} of baseline"
        )


if __name__ == "__main__":
    main()
