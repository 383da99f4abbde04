"""``haoi data``: build a HAOI-Lang dataset, print its statistics, render a sequence.

Registered through the ``haoi.commands`` entry-point group as
``data = "haoi_envs.data.cli:register"``.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import sys

from haoi_envs.cli.outputs import add_overwrite_argument, add_quiet_argument, check_output
from haoi_envs.config import field_default
from haoi_envs.constants import CATEGORIES
from haoi_envs.data.schema import SPLITS


def available_cpus() -> int:
    """CPU cores this process may run on: its affinity mask where the OS has one (Linux; a
    container or ``taskset`` limits it), else ``os.cpu_count()``; at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # macOS and Windows have no affinity mask
        return max(1, os.cpu_count() or 1)


def register(subparsers) -> None:
    """Adds ``data build``, ``data stats`` and ``data show``."""
    from haoi_envs.data.build import BuildConfig
    from haoi_envs.data.synthesis import TASK_SAMPLING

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
    d = functools.partial(field_default, BuildConfig)
    b.add_argument("--instances-per-category", type=int, default=d("instances_per_category"),
                   metavar="N", help=f"default {d('instances_per_category')}")  # fmt: skip
    b.add_argument(
        "--grasps-per-instance",
        type=int,
        default=d("grasps_per_instance"),
        metavar="K",
        help=f"grasp points (one attempt each) per instance (default {d('grasps_per_instance')})",
    )
    b.add_argument("--frames", type=int, default=d("frames"),
                   help=f"frames per sequence (default {d('frames')})")  # fmt: skip
    cores = available_cpus()
    b.add_argument(
        "--workers",
        type=int,
        default=cores,
        metavar="W",
        help=f"worker processes (local) or tasks in flight (ray); default: the {cores} CPU "
        "cores this process may use",
    )
    b.add_argument("--seed", type=int, default=d("seed"), metavar="S")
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
        "--task-sampling",
        choices=TASK_SAMPLING,
        default=None,
        help="how each instance's start and goal values are chosen (physics synthesis): uniform "
        "(drawn over the range, the default) or table (the ten fixed fractions of generator "
        "version 1)",
    )
    b.add_argument(
        "--splits",
        nargs="+",
        default=None,
        choices=SPLITS,
        help="build only the instances these splits hold (assigned as in a full build; e.g. "
        "--splits test --grasps-per-instance 160: more episodes on the same unseen objects)",
    )
    b.add_argument(
        "--overwrite",
        action="store_true",
        help="rebuild shards that were made with other arguments",
    )
    add_quiet_argument(b)
    b.add_argument(
        "--estimate",
        action="store_true",
        help="time a small sample build here and print the projected time and size; build nothing",
    )
    b.set_defaults(func=cmd_build)

    s = sub.add_parser(
        "stats",
        help="print a dataset's statistics per category",
        description="Prints the manifest's statistics after checking that every shard it lists "
        "is there with the size it lists (--verify: and the SHA-256); a damaged shard is an "
        "error that names it.",
    )
    add_data_arguments(s)
    s.add_argument("--json", action="store_true", help="print the statistics as JSON")
    s.add_argument(
        "--verify", action="store_true", help="check every shard's SHA-256 too, not only its size"
    )
    s.set_defaults(func=cmd_stats)

    sh = sub.add_parser("show", help="render one sequence with its caption to MP4 or GIF")
    add_data_arguments(sh)
    sh.add_argument("--index", type=int, default=0, help="sequence index within the split")
    sh.add_argument(
        "--split",
        default=None,
        choices=("train", "val", "test"),
        help="split to index into (default: all sequences)",
    )
    sh.add_argument("--out", required=True, metavar="FILE",
                    help="output .mp4 or .gif (an existing file needs --overwrite)")  # fmt: skip
    sh.add_argument("--size", type=int, default=480,
                    help="scene width and height, pixels (caption band below)")  # fmt: skip
    sh.add_argument("--fps", type=int, default=25)
    add_overwrite_argument(sh, "an existing video file")
    sh.set_defaults(func=cmd_show)  # fmt: skip


def add_data_arguments(parser) -> None:
    """The dataset as every subcommand takes it, ``--data DIR`` (a positional ``DIR`` also
    works here, as it did before)."""
    parser.add_argument("--data", default=None, metavar="DIR", help="HAOI-Lang dataset directory")
    parser.add_argument("dir", nargs="?", default=None, metavar="DIR", help=argparse.SUPPRESS)


def data_dir(args: argparse.Namespace) -> str:
    """The dataset directory of :func:`add_data_arguments`.

    Raises:
        InvalidArgumentError: none given, or two different ones.
    """
    from haoi_envs.errors import InvalidArgumentError

    if args.data and args.dir and os.path.abspath(args.data) != os.path.abspath(args.dir):
        raise InvalidArgumentError(f"two datasets given: --data {args.data!r} and {args.dir!r}")
    root = args.data or args.dir
    if not root:
        raise InvalidArgumentError("no dataset given: pass --data DIR")
    return root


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
        options={} if args.task_sampling is None else {"task_sampling": args.task_sampling},
        splits=None if args.splits is None else tuple(args.splits),
    )
    if args.estimate:
        from haoi_envs.data.estimate import estimate_build, format_estimate

        print(format_estimate(estimate_build(config), config.workers))
        return 0
    manifest = build_dataset(config, progress=not args.quiet, overwrite=args.overwrite)
    print(format_stats_table(manifest.stats))
    secs = manifest.build.get("seconds", 0.0)
    total = manifest.stats.get("total", {})
    print(f"{len(manifest.shards)} shards, {total.get('bytes', 0) / 1e6:.1f} MB, "
          f"{secs:.1f} s -> {os.path.abspath(args.out)}")  # fmt: skip
    return 0


def cmd_stats(args: argparse.Namespace) -> int:
    from haoi_envs.data.manifest import format_stats_table, load_manifest

    root = data_dir(args)
    m = load_manifest(root)
    check_shards(root, m, sha256=args.verify)
    checked = "sha256" if args.verify else "size"
    if args.json:
        print(json.dumps({"stats": m.stats, "splits": m.splits, "build": m.build,
                          "shards_checked": checked}, indent=1))  # fmt: skip
        return 0
    print(format_stats_table(m.stats))
    sp = m.stats.get("total", {}).get("splits", {})
    print("instances per split: " + ", ".join(f"{k} {v}" for k, v in sp.items()))
    if args.verify:
        print(f"all {len(m.shards)} shards verified")
    else:
        print(f"all {len(m.shards)} shards present with their sizes (SHA-256 not checked: "
              "--verify checks it)")  # fmt: skip
    if not m.build.get("complete", True):
        print(f"incomplete build; failed: {', '.join(m.build.get('failed', []))}", file=sys.stderr)
    return 0


def check_shards(root: str, manifest, sha256: bool = False) -> None:
    """Checks that every shard of a manifest is there, with its size (and SHA-256).

    Args:
        root: the dataset directory.
        manifest: its :class:`~haoi_envs.data.manifest.Manifest`.
        sha256: also compare each shard's SHA-256 (reads every byte).

    Raises:
        CorruptShardError: the first shard that is missing, of another size (truncated or
            replaced) or with another digest, named.
    """
    from haoi_envs.data.errors import CorruptShardError
    from haoi_envs.data.shard import sha256_file

    for s in manifest.shards:
        path = os.path.join(root, s.file)
        if not os.path.isfile(path):
            raise CorruptShardError(path, "file is missing")
        size = os.path.getsize(path)
        if size != s.bytes:
            raise CorruptShardError(
                path, f"it is {size} bytes, the manifest says {s.bytes} (truncated or replaced)"
            )
        if sha256 and sha256_file(path) != s.sha256:
            raise CorruptShardError(path, "SHA-256 does not match the manifest")


def cmd_show(args: argparse.Namespace) -> int:
    from haoi_envs.data.dataset import HaoiLangDataset
    from haoi_envs.data.manifest import MANIFEST_NAME
    from haoi_envs.data.replay import render_sequence
    from haoi_envs.errors import InvalidArgumentError

    root = data_dir(args)
    ds = HaoiLangDataset(root, split=args.split, verify=False)
    inputs = [os.path.join(root, MANIFEST_NAME)]
    inputs += [os.path.join(root, s.file) for s in ds.manifest.shards]
    check_output(args.out, inputs=inputs, overwrite=args.overwrite, what="video file")
    if not -len(ds) <= args.index < len(ds):
        raise InvalidArgumentError(
            f"--index {args.index} is out of range: the {args.split or 'whole'} split holds "
            f"{len(ds)} sequences"
        )
    rec = ds.record(args.index)
    path = render_sequence(rec, args.out, width=args.size, fps=args.fps, scene_height=args.size)
    print(f"{rec.category} {rec.instance} ({rec.variant}), {rec.task}, {rec.num_frames} frames")
    print(rec.caption)
    print(path)
    return 0
