"""``haoi data``: build a HAOI-Lang dataset, print its statistics, render a sequence.

Registered through the ``haoi.commands`` entry-point group as
``data = "haoi_envs.data.cli:register"``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from haoi_envs.constants import CATEGORIES


def register(subparsers) -> None:
    """Adds ``data build``, ``data stats`` and ``data show``."""
    p = subparsers.add_parser("data", help="build, inspect and render the HAOI-Lang dataset")
    sub = p.add_subparsers(dest="data_command", metavar="ACTION", required=True)

    b = sub.add_parser("build", help="synthesise sequences and write a sharded HDF5 dataset")
    b.add_argument(
        "--categories",
        nargs="+",
        default=list(CATEGORIES),
        metavar="CATEGORY",
        help=f"categories to build (default: all of {', '.join(CATEGORIES)})",
    )
    b.add_argument("--instances-per-category", type=int, default=40, metavar="N")
    b.add_argument(
        "--grasps-per-instance",
        type=int,
        default=200,
        metavar="K",
        help="grasp points (one attempt each) per instance (default 200)",
    )
    b.add_argument("--frames", type=int, default=100, help="frames per sequence (default 100)")
    b.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="W",
        help="worker processes (local) or tasks in flight (ray)",
    )
    b.add_argument("--seed", type=int, default=0, metavar="S")
    b.add_argument("--out", required=True, metavar="DIR", help="output directory")
    b.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local processes, or an existing Ray cluster (needs 'pip install ray')",
    )
    b.add_argument(
        "--variants",
        nargs="+",
        default=None,
        help="build these variants of every instance (default: each instance's own)",
    )
    b.add_argument(
        "--generator",
        default=None,
        metavar="MODULE:FUNCTION",
        help="sequence generator (default: physics synthesis)",
    )
    b.add_argument(
        "--overwrite",
        action="store_true",
        help="rebuild shards that were made with other arguments",
    )
    b.add_argument("--no-progress", action="store_true", help="no progress bar")
    b.add_argument(
        "--estimate",
        action="store_true",
        help="time a small sample build here and print the projected time and size; build nothing",
    )
    b.set_defaults(func=cmd_build)

    s = sub.add_parser("stats", help="print a dataset's statistics per category")
    s.add_argument("dir", metavar="DIR")
    s.add_argument("--json", action="store_true", help="print the statistics as JSON")
    s.add_argument("--verify", action="store_true", help="check every shard's SHA-256 too")
    s.set_defaults(func=cmd_stats)

    sh = sub.add_parser("show", help="render one sequence with its caption to MP4 or GIF")
    sh.add_argument("dir", metavar="DIR")
    sh.add_argument("--index", type=int, default=0, help="sequence index within the split")
    sh.add_argument(
        "--split",
        default=None,
        choices=("train", "val", "test"),
        help="split to index into (default: all sequences)",
    )
    sh.add_argument("--out", required=True, metavar="FILE", help="output .mp4 or .gif")
    sh.add_argument("--size", type=int, default=480, help="image width, pixels")
    sh.add_argument("--fps", type=int, default=25)
    sh.set_defaults(func=cmd_show)  # fmt: skip


def cmd_build(args: argparse.Namespace) -> int:
    from haoi_envs.data.build import DEFAULT_GENERATOR, BuildConfig, build_dataset
    from haoi_envs.data.manifest import format_stats_table

    config = BuildConfig(
        out=args.out,
        categories=tuple(args.categories),
        instances_per_category=args.instances_per_category,
        grasps_per_instance=args.grasps_per_instance,
        seed=args.seed,
        workers=args.workers,
        backend=args.backend,
        frames=args.frames,
        generator=args.generator or DEFAULT_GENERATOR,
        variants=None if args.variants is None else tuple(args.variants),
    )
    if args.estimate:
        from haoi_envs.data.estimate import estimate_build, format_estimate

        print(format_estimate(estimate_build(config), config.workers))
        return 0
    manifest = build_dataset(config, progress=not args.no_progress, overwrite=args.overwrite)
    print(format_stats_table(manifest.stats))
    secs = manifest.build.get("seconds", 0.0)
    total = manifest.stats.get("total", {})
    print(f"{len(manifest.shards)} shards, {total.get('bytes', 0) / 1e6:.1f} MB, "
          f"{secs:.1f} s -> {os.path.abspath(args.out)}")  # fmt: skip
    return 0


def cmd_stats(args: argparse.Namespace) -> int:
    from haoi_envs.data.errors import CorruptShardError
    from haoi_envs.data.manifest import format_stats_table, load_manifest
    from haoi_envs.data.shard import sha256_file

    m = load_manifest(args.dir)
    if args.verify:
        for s in m.shards:
            path = os.path.join(args.dir, s.file)
            if not os.path.isfile(path):
                raise CorruptShardError(path, "file is missing")
            if sha256_file(path) != s.sha256:
                raise CorruptShardError(path, "SHA-256 does not match the manifest")
    if args.json:
        print(json.dumps({"stats": m.stats, "splits": m.splits, "build": m.build}, indent=1))
        return 0
    print(format_stats_table(m.stats))
    sp = m.stats.get("total", {}).get("splits", {})
    print("instances per split: " + ", ".join(f"{k} {v}" for k, v in sp.items()))
    if args.verify:
        print(f"all {len(m.shards)} shards verified")
    if not m.build.get("complete", True):
        print(f"incomplete build; failed: {', '.join(m.build.get('failed', []))}", file=sys.stderr)
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    from haoi_envs.data.dataset import HaoiLangDataset
    from haoi_envs.data.replay import render_sequence
    from haoi_envs.errors import InvalidArgumentError

    ds = HaoiLangDataset(args.dir, split=args.split, verify=False)
    if not -len(ds) <= args.index < len(ds):
        raise InvalidArgumentError(
            f"--index {args.index} is out of range: the {args.split or 'whole'} split holds "
            f"{len(ds)} sequences"
        )
    rec = ds.record(args.index)
    path = render_sequence(rec, args.out, width=args.size, fps=args.fps)
    print(f"{rec.category} {rec.instance} ({rec.variant}), {rec.task}, {rec.num_frames} frames")
    print(rec.caption)
    print(path)
    return 0
