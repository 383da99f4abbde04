"""The tokenizer ablation table of the paper, on a small budget: same data, same steps, one run.

Rows: codebook size (512 / 1024 / 2048), codebook dimension (256 / 512 / 1024), quantiser
(nearest-neighbour with commitment vs EMA updates with dead-code reset; one shared codebook), and
token variants (<g,l>, <g,l,r>, <g,l,r,j>, <g,l,r x2,j>, <g,l,r x3,j>), and this repository's two
design choices (the hand in the moved part's rest frame, on by default; a refinement encoder that
also sees the coarse hand, off by default). Each row trains from the
same seed for ``--steps`` steps and is evaluated on the dataset's held-out (val) instances.
The first row is the default configuration: the baseline every other row is read against.
Keypoint error is reported with nearest-entry tokens (``mpjpe_mm``, as in training's validation)
and with the encoder's search (``search_mpjpe_mm``, ``Tokenizer.encode``'s default).

Run: ``python benchmarks/ablate_tokenizer.py --data DIR [--steps 300] [--rows size,variant]``
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import tempfile
import time

from haoi_envs.data import HaoiLangDataset
from policies.tokenizer import (
    FrameTable,
    Tokenizer,
    TokenizerConfig,
    TrainConfig,
    evaluate,
    train_tokenizer,
)
from policies.tokenizer.config import DEFAULT_SEARCH

GROUPS: dict[str, list[tuple[str, dict]]] = {
    "default": [("<g,l,r,j> 1024x512 (default)", {})],
    "size": [("codebook 512", {"codebook_size": 512}), ("codebook 2048", {"codebook_size": 2048})],
    "dim": [("dimension 256", {"codebook_dim": 256}), ("dimension 1024", {"codebook_dim": 1024})],
    "quantizer": [
        ("EMA + dead-code reset", {"ema": True}),
        ("one shared codebook", {"shared_codebook": True}),
    ],
    "variant": [(f"variant {v}", {"variant": v}) for v in ("gl", "glr", "glr2j", "glr3j")],
    "design": [
        ("object frame (no rest frame)", {"articulated_frame": False}),
        ("refinement enc. sees coarse", {"residual_encoder": True}),
        ("translation from object origin", {"anchor_translation": False}),
        ("<j> on the joint axis (1 value)", {"joint_axis_frame": True}),
        ("encoders without keypoints", {"keypoint_input": False}),
    ],
}
COLUMNS = ("mpjpe_mm", "search_mpjpe_mm", "vertex_error_mm", "joint_error_deg", "joint_error_mm",
           "penetration_depth_mm")  # fmt: skip


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--data", required=True, help="a HAOI-Lang dataset (haoi data build)")
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--batch-size", type=int, default=128)
    p.add_argument("--num-points", type=int, default=512, help="object points (paper: 2048)")
    p.add_argument("--rows", default=",".join(GROUPS), help=f"groups among {', '.join(GROUPS)}")
    p.add_argument("--out", default=None, help="run folders (default: a temporary folder)")
    args = p.parse_args()
    groups = ["default"] + [g for g in args.rows.split(",") if g and g != "default"]
    base = TokenizerConfig(num_points=args.num_points)
    out = args.out or tempfile.mkdtemp(prefix="haoi-ablation-")
    val = FrameTable(HaoiLangDataset(args.data, "val"), args.num_points,
                     max_frames=TrainConfig(data=args.data, out=out).val_frames)  # fmt: skip
    rows = []
    for g in groups:
        for name, change in GROUPS[g]:
            cfg = dataclasses.replace(base, **change)
            t = time.perf_counter()
            run = os.path.join(out, name.replace(" ", "_"))
            res = train_tokenizer(
                TrainConfig(data=args.data, out=run,
                            steps=args.steps, batch_size=args.batch_size, val_every=args.steps,
                            progress=False, resume=False),
                cfg,
            )  # fmt: skip
            m = dict(res.metrics)
            searched = evaluate(Tokenizer.load(run).model, val, volume_frames=0,
                                search=DEFAULT_SEARCH)  # fmt: skip
            m["search_mpjpe_mm"] = searched["mpjpe_mm"]
            cuc = [v for k, v in m.items() if k.startswith("cuc_")]
            rows.append((name, m, min(cuc) if cuc else float("nan"), time.perf_counter() - t))
            print(f"done: {name} ({rows[-1][3]:.0f} s)", flush=True)
    head = f"{'configuration':<30}" + "".join(f"{c:>21}" for c in COLUMNS)
    print(f"\n{args.steps} steps each, batch {args.batch_size}, held-out instances\n")
    print(head + f"{'min CUC':>9}{'s':>6}")
    for name, m, cuc, secs in rows:
        vals = "".join(f"{m.get(c, float('nan')):>21.2f}" for c in COLUMNS)
        print(f"{name:<30}{vals}{cuc:>9.3f}{secs:>6.0f}")


if __name__ == "__main__":
    main()
