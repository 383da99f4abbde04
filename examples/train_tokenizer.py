"""Trains a small <g, l, r, j> tokenizer, then tokenizes and reconstructs a held-out sequence.

Without ``--data`` a tiny physics-synthesised HAOI-Lang dataset (laptops, 3 instances) is built
into ``OUT/data`` first. Prints the tokens of the first validation sequence and the errors of its
reconstruction.

Usage: ``python examples/train_tokenizer.py [--out out/tokenizer] [--data DIR] [--steps 60]``
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import torch

from haoi_envs.data import HaoiLangDataset
from policies.tokenizer import Tokenizer, TokenizerConfig, TrainConfig, train_tokenizer

SMALL = TokenizerConfig(codebook_size=128, codebook_dim=64, hidden_dim=128, num_points=256)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="out/tokenizer", help="run directory")
    ap.add_argument("--data", default=None, help="HAOI-Lang dataset (default: build a tiny one)")
    ap.add_argument("--steps", type=int, default=60)
    args = ap.parse_args()
    data = args.data
    if data is None:
        from haoi_envs.data import BuildConfig, build_dataset

        data = os.path.join(args.out, "data")
        build_dataset(
            BuildConfig(out=data, categories=("laptop",), instances_per_category=3,
                        grasps_per_instance=4, frames=20, targets_per_instance=2, seed=0),
            progress=False,
        )  # fmt: skip
    cfg = TrainConfig(data=data, out=os.path.join(args.out, "run"), steps=args.steps,
                      batch_size=64, val_every=max(1, args.steps // 2), volume_frames=2,
                      progress=False)  # fmt: skip
    res = train_tokenizer(cfg, SMALL)
    print(f"trained {res.step} steps, {res.frames_per_second:.0f} frames/s; {res.checkpoint}")

    tok = Tokenizer.load(cfg.out)
    val = HaoiLangDataset(data, "val")
    item, obj = val[0], val.object(0)
    tokens = tok.encode(item, obj)
    print(f"tokens {tuple(tokens.shape)} {list(tok.config.token_names)}; first frames:")
    print(tokens[:4].tolist())
    out = tok.decode(tokens, obj, item["hand_shape"], joint=item["joint"])
    gt = tok.model.hand(item["hand_rot"], item["hand_pose"], item["hand_trans"], item["hand_shape"])
    mpjpe = 1000 * (out.keypoints - gt.keypoints).norm(dim=-1).mean()
    jerr = torch.rad2deg((out.joint_vec - item["object_J"]).norm(dim=-1).mean())
    print(f"held-out {obj.name}: MPJPE {mpjpe:.1f} mm, joint error {jerr:.2f} deg")


if __name__ == "__main__":
    main()
