"""Tokenizer throughput and held-out reconstruction, against baselines measured in the same run.

Numbers:

* training throughput, frames/s, of the paper's configuration (4 codebooks of 1024 x 512, 2048
  object points, batch 128) on this machine; baseline: the mesh-space floor of the objective
  alone (the MANO-like hand forward + backward for the same four meshes per frame), so the ratio
  says how much the networks, codebooks and SDF add;
* encode + decode throughput, frames/s (decode includes the 778-vertex mesh), batched; baseline:
  the same calls one frame at a time. Target: >= 10,000 frames/s. Also the encoder's frames/s
  with its search of ``--search`` candidates (``Tokenizer.encode``'s default);
* reconstruction on held-out instances (the dataset's ``val`` split, every frame by default):
  MPJPE and vertex error (mm), joint-state error (deg for revolute, mm for prismatic), penetration
  depth (mm) and approximate volume (cm^3), Codebook Update Coverage and perplexity per codebook,
  printed next to the targets (keypoint error <= 5 mm, joint error <= 1 deg or 2 mm, coverage
  >= 0.5), once with nearest-entry tokens and once with the encoder's search (the targets are
  checked on the search's column). With ``--run RUN`` the numbers are those of a trained run
  (``haoi train tokenizer``, the default configuration); without it, of a short training of a
  small configuration.

Data: ``--data DIR`` (a HAOI-Lang dataset); without it, a small physics-synthesised dataset is
built once into ``--cache`` (all categories, 5 instances each, 12 grasps, 30 frames).

Run: ``python benchmarks/bench_tokenizer.py [--data DIR] [--run RUN | --steps 400] [--search K]``
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import torch

from haoi_envs.data import HaoiLangDataset
from policies.tokenizer import FrameTable, TokenizerConfig, TokenizerModel
from policies.tokenizer.config import DEFAULT_SEARCH
from policies.tokenizer.trainer import ObjectGroupedSampler, TrainConfig, batch_indices

TARGET_CODEC_FPS = 10_000.0
TARGETS = {"mpjpe_mm": 5.0, "joint_error_deg": 1.0, "joint_error_mm": 2.0}
TARGET_CUC = 0.5
SMALL = dict(codebook_size=512, codebook_dim=128, hidden_dim=256, num_points=512)
"""The configuration trained for the reconstruction numbers (the CPU cannot train the paper's
1024 x 512 with 2048 points far enough in a benchmark run)."""


def build_data(cache: str) -> str:
    """A small physics-synthesised dataset (built once into ``cache``)."""
    from haoi_envs.data.build import BuildConfig, build_dataset

    cfg = BuildConfig(out=cache, instances_per_category=5, grasps_per_instance=12, frames=30,
                      targets_per_instance=4, seed=0, workers=2)  # fmt: skip
    build_dataset(cfg, progress=True)
    return cache


def _timeit(fn, repeats: int) -> float:
    fn()  # warm-up
    t0 = time.perf_counter()
    for _ in range(repeats):
        fn()
    return (time.perf_counter() - t0) / repeats


def train_throughput(table: FrameTable, batch: int, repeats: int) -> dict[str, float]:
    """Frames/s of one optimisation step of the paper's configuration, and of the mesh floor."""
    torch.manual_seed(0)
    model = TokenizerModel(TokenizerConfig())
    opt = torch.optim.Adam([p for p in model.parameters() if p.requires_grad], lr=1e-3)
    b = table.batch(batch_indices(0, len(table), batch, 0))
    per = TrainConfig(data="", out="").frames_per_object
    grouped = table.batch(ObjectGroupedSampler(table.object_index, batch, per, 0).indices(0))

    def step(fb) -> None:
        _, loss = model(fb)
        opt.zero_grad()
        loss.total.backward()
        opt.step()

    t_uniform = _timeit(lambda: step(b), repeats)
    t_step = _timeit(lambda: step(grouped), repeats)
    hand = model.hand
    zero = torch.zeros(len(b), 45)

    def floor() -> None:
        rot = b.rot.clone().requires_grad_(True)
        total = hand(rot, zero, b.trans).vertices.sum()
        for _ in range(3):
            total = total + hand(rot, b.pose, b.trans).vertices.sum()
        total.backward()

    t_floor = _timeit(floor, repeats)
    n = len(b)
    return {"train_fps": n / t_step, "uniform_batch_fps": n / t_uniform, "floor_fps": n / t_floor,
            "ratio": t_floor / t_step, "frames_per_object": per}  # fmt: skip


def codec_throughput(table: FrameTable, frames: int, single: int, search: int) -> dict[str, float]:
    """Encode + decode frames/s, batched and one frame at a time (paper configuration), and
    the encoder's frames/s with its search of ``search`` candidates."""
    torch.manual_seed(0)
    model = TokenizerModel(TokenizerConfig()).eval()
    idx = torch.arange(min(frames, len(table)))
    b = table.batch(idx)

    def batched() -> None:
        tok = model.encode(b)
        model.decode(tok, b.object_index, b.objects, None, b.joint)

    t_batched = _timeit(batched, 3)
    singles = [table.batch(idx[i : i + 1]) for i in range(min(single, len(idx)))]

    def one_by_one() -> None:
        for s in singles:
            model.decode(model.encode(s), s.object_index, s.objects, None, s.joint)

    t_single = _timeit(one_by_one, 1)
    enc = _timeit(lambda: model.encode(b), 3)
    tok = model.encode(b)
    dec = _timeit(lambda: model.decode(tok, b.object_index, b.objects, None, b.joint), 3)
    enc_search = _timeit(lambda: model.encode(b, search=search), 1)
    return {
        "encode_search_fps": len(idx) / enc_search,
        "codec_fps": len(idx) / t_batched,
        "encode_fps": len(idx) / enc,
        "decode_fps": len(idx) / dec,
        "single_fps": len(singles) / t_single,
    }


def short_training(data: str, steps: int, batch: int, lr: float, out: str) -> dict:
    """Trains the small configuration and evaluates on the val split (held-out instances)."""
    from policies.tokenizer import train_tokenizer

    cfg = TrainConfig(data=data, out=out, steps=steps, batch_size=batch, lr=lr,
                      val_every=max(1, steps // 4), val_frames=2048, volume_frames=16,
                      seed=0, device="cpu", progress=True, resume=False)  # fmt: skip
    t0 = time.perf_counter()
    res = train_tokenizer(cfg, TokenizerConfig(**SMALL))
    return {"seconds": time.perf_counter() - t0, "fps": res.frames_per_second, **res.metrics}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=None, help="HAOI-Lang dataset (default: build one)")
    ap.add_argument("--cache", default=os.path.join(tempfile.gettempdir(), "haoi-bench-tok-data"))
    ap.add_argument("--steps", type=int, default=400, help="training steps of the short run")
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--out", default=None, help="run directory of the short training")
    ap.add_argument("--run", default=None, help="evaluate this trained run instead of training")
    ap.add_argument("--search", type=int, default=DEFAULT_SEARCH,
                    help="candidates of the encoder's search (default %(default)s)")  # fmt: skip
    ap.add_argument("--val-frames", type=int, default=0,
                    help="held-out frames evaluated (default 0: all)")  # fmt: skip
    args = ap.parse_args()
    torch.set_num_threads(max(1, os.cpu_count() or 1))
    data = args.data
    if data is None:
        data = args.cache if os.path.isfile(os.path.join(args.cache, "manifest.json")) else None
        data = data or build_data(args.cache)
    train_ds = HaoiLangDataset(data, "train")
    table = FrameTable(train_ds, TokenizerConfig().num_points)
    val_n = len(FrameTable(HaoiLangDataset(data, "val"), 16))
    print(
        f"data {data}: {len(train_ds)} train sequences, {len(table)} train frames, "
        f"{val_n} val frames (held-out instances); torch threads {torch.get_num_threads()}"
    )

    tp = train_throughput(table, args.batch, repeats=3)
    print(
        f"train step, paper config (1024x512, 2048 pts), batch {args.batch} of "
        f"{args.batch // tp['frames_per_object']} objects: {tp['train_fps']:.0f} frames/s "
        f"({tp['uniform_batch_fps']:.0f} with frames drawn uniformly); baseline mesh-loss floor "
        f"{tp['floor_fps']:.0f} frames/s; ratio tokenizer/floor {tp['ratio']:.2f}"
    )
    cd = codec_throughput(table, frames=8192, single=64, search=args.search)
    ratio = cd["codec_fps"] / cd["single_fps"]
    met = {k: "met" if cd[k] >= TARGET_CODEC_FPS else "NOT met" for k in cd}
    print(
        f"paper config, batched ({min(8192, len(table))} frames): encode {cd['encode_fps']:.0f} "
        f"frames/s ({met['encode_fps']}), decode incl. mesh {cd['decode_fps']:.0f} frames/s "
        f"({met['decode_fps']}), encode+decode round trip {cd['codec_fps']:.0f} frames/s "
        f"({met['codec_fps']}; target >= {TARGET_CODEC_FPS:.0f}); baseline round trip one frame "
        f"at a time: {cd['single_fps']:.0f} frames/s; ratio {ratio:.1f}x; encode with the "
        f"search of {args.search} candidates {cd['encode_search_fps']:.0f} frames/s "
        f"({met['encode_search_fps']})"
    )

    from policies.tokenizer import Tokenizer, evaluate

    if args.run:
        run = args.run
        reproduce = f"--run {args.run}"
    else:
        run = args.out or tempfile.mkdtemp(prefix="haoi-bench-tok-run-")
        st = short_training(data, args.steps, args.batch, args.lr, run)
        print(
            f"short training: {args.steps} steps x {args.batch} frames, config {SMALL}, lr "
            f"{args.lr}: {st['seconds']:.0f} s ({st['fps']:.0f} frames/s incl. validation); run "
            f"{run}"
        )
        reproduce = f"--steps {args.steps}"
    tok = Tokenizer.load(run)
    val = FrameTable(HaoiLangDataset(data, "val"), tok.config.num_points,
                     max_frames=args.val_frames or None)  # fmt: skip
    print(f"run {run}: config {tok.config}")
    m: dict[str, dict[str, float]] = {}
    for search in (1, args.search):
        t0 = time.perf_counter()
        m[f"search_{search}"] = evaluate(tok.model, val, search=search)
        secs = time.perf_counter() - t0
        print(f"evaluated {len(val)} held-out frames with search {search} in {secs:.1f} s "
              f"({len(val) / secs:.0f} fps)")  # fmt: skip
    near, best = m["search_1"], m[f"search_{args.search}"]
    print(f"held-out reconstruction (val split): nearest entries | search of {args.search}")
    for k, v in near.items():
        w = best[k]
        tgt = TARGETS.get(k)
        if k.startswith("cuc_"):
            tgt_s = f"   target >= {TARGET_CUC}: {'met' if w >= TARGET_CUC else 'not met'}"
        elif tgt is not None:
            tgt_s = f"   target <= {tgt}: {'met' if w <= tgt else 'not met'}"
        else:
            tgt_s = ""
        print(f"  {k:24s} {v:10.4f} | {w:10.4f}{tgt_s}")
    print(json.dumps({"train": tp, "codec": cd, "reconstruction": m}))
    print(f"reproduce: python benchmarks/bench_tokenizer.py --data {data} {reproduce}")


if __name__ == "__main__":
    main()
