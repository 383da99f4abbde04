"""Trains a small manipulation language model on a frozen tokenizer, then generates, predicts and
interpolates hand motion for a held-out laptop, and replays the generated motion with physics.

Without ``--data`` a tiny physics-synthesised HAOI-Lang dataset (laptops, 3 instances) is built
into ``OUT/data`` and a small tokenizer is trained on it first (``--tokenizer`` skips that).

Usage: ``python examples/train_lm.py [--out out/lm] [--data DIR --tokenizer TOKRUN] [--steps 40]``
"""

from __future__ import annotations

import argparse
import os
from dataclasses import replace

os.environ.setdefault("MUJOCO_GL", "egl")

from haoi_envs.data import HaoiLangDataset
from haoi_envs.data.schema import motion_start
from policies.lm import LMConfig, LMTrainConfig, TokenPolicy, physics_check, train_lm
from policies.tokenizer import TokenizerConfig, TrainConfig, train_tokenizer

SMALL_TOKENIZER = TokenizerConfig(codebook_size=64, codebook_dim=32, hidden_dim=64, num_points=128)
SMALL_LM = replace(LMConfig(), d_model=64, num_layers=2, num_heads=2, frame_stride=4,
                   object_points=128)  # fmt: skip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="out/lm", help="output directory")
    ap.add_argument("--data", default=None, help="HAOI-Lang dataset (default: build a tiny one)")
    ap.add_argument("--tokenizer", default=None, help="a tokenizer run (default: train one)")
    ap.add_argument("--steps", type=int, default=40)
    args = ap.parse_args()
    data, tok = args.data, args.tokenizer
    if data is None:
        from haoi_envs.data import BuildConfig, build_dataset

        data = os.path.join(args.out, "data")
        build_dataset(
            BuildConfig(out=data, categories=("laptop",), instances_per_category=3,
                        grasps_per_instance=4, frames=40, targets_per_instance=2, seed=0),
            progress=False,
        )  # fmt: skip
    if tok is None:
        tok = os.path.join(args.out, "tokenizer")
        train_tokenizer(TrainConfig(data=data, out=tok, steps=30, batch_size=64, val_every=30,
                                    volume_frames=0, progress=False), SMALL_TOKENIZER)  # fmt: skip
    run = os.path.join(args.out, "run")
    res = train_lm(
        LMTrainConfig(data=data, tokenizer=tok, out=run, steps=args.steps, batch_size=8,
                      val_every=args.steps, val_sequences=8, search=1, progress=False),
        SMALL_LM,
    )  # fmt: skip
    print(f"trained {res.step} steps, {res.tokens_per_second:.0f} target ids/s; "
          f"held-out generation NLL {res.metrics['generation_nll']:.2f}")  # fmt: skip

    policy = TokenPolicy.load(run)
    split = "test" if len(HaoiLangDataset(data, "test")) else "train"
    ds = HaoiLangDataset(data, split)
    item, obj = ds.raw(0), ds.object(0)
    print(f"{split} object {obj.name}: {item['instruction']}")
    for task in ("generation", "prediction", "interpolation"):
        context = None if task == "generation" else item
        seq = policy.propose(item["instruction"], obj, task, context=context, n=1, seed=0,
                             joint=int(item["joint"]), q_start=motion_start(item))[0]  # fmt: skip
        q = seq.arrays["object_q"][:, int(item["joint"])]
        path = seq.save(os.path.join(args.out, f"{task}.npz"))
        print(f"{task}: {len(seq.tokens)} keyframes, {len(q)} frames, joint {q[0]:.2f} -> "
              f"{q[-1]:.2f} rad; {path}")  # fmt: skip
        if task == "generation":
            check = physics_check(seq.as_dict(), obj.category, obj.instance, obj.variant or None,
                                  target=float(item["goal"][int(item["joint"])]))  # fmt: skip
            print(f"physics: the joint reached {check.reached:.2f} of {check.target:.2f} rad "
                  f"({'success' if check.success else 'missed'})")  # fmt: skip


if __name__ == "__main__":
    main()
