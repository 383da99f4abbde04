"""``haoi objects``: list the articulated objects and render an instance."""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from haoi_envs.cli.outputs import add_overwrite_argument, check_output
from haoi_envs.constants import CATEGORIES


def register(subparsers) -> None:
    """Adds ``objects list``, ``objects show`` and ``objects gallery``."""
    from haoi_envs.cli import gallery

    p = subparsers.add_parser("objects", help="list the articulated objects, render an instance")
    sub = p.add_subparsers(dest="objects_command", metavar="ACTION", required=True)
    ls = sub.add_parser(
        "list", help="categories, variants, instance counts and size ranges (over every instance)"
    )
    ls.add_argument("--json", action="store_true", help="print JSON instead of a table")
    ls.set_defaults(func=cmd_list)
    sh = sub.add_parser("show", help="render one instance to a PNG and print its joints and sizes")
    sh.add_argument("category", help=f"one of {', '.join(CATEGORIES)}")
    sh.add_argument("--instance", type=int, default=0)
    sh.add_argument("--variant", default=None)
    sh.add_argument("--open", type=float, default=0.6, help="joint state, fraction of its range")
    sh.add_argument("--out", default=None, help="PNG path (default: out/<category>_<i>.png)")
    sh.add_argument("--size", type=int, default=480, help="image width and height, pixels")
    add_overwrite_argument(sh, "an existing PNG")
    sh.set_defaults(func=cmd_show)
    gallery.add_parser(sub)


def cmd_list(args: argparse.Namespace) -> int:
    from haoi_envs.objects import INSTANCES_PER_CATEGORY, make_object, variants

    rows = []
    for c in CATEGORIES:
        for v in variants(c):
            # every instance (cheap: no meshes are built), so the ranges are the true ones
            sizes = np.array(
                [make_object(c, i, variant=v).size_m for i in range(INSTANCES_PER_CATEGORY)]
            )
            obj = make_object(c, 0, variant=v)
            rows.append(
                {
                    "category": c,
                    "variant": v,
                    "instances": INSTANCES_PER_CATEGORY,
                    "joint_type": obj.joint_type,
                    "joints": obj.num_joints,
                    "size_min_cm": (100 * sizes.min(0)).round(1).tolist(),
                    "size_max_cm": (100 * sizes.max(0)).round(1).tolist(),
                }
            )
    if args.json:
        print(json.dumps(rows, indent=1))
        return 0
    print(
        f"{'category':<11}{'variant':<9}{'n':>4}  {'joint':<10}{'J':>2}  "
        "size range x*y*z over all n instances (cm)"
    )
    for r in rows:
        lo, hi = r["size_min_cm"], r["size_max_cm"]
        rng = " x ".join(f"{a:.1f}-{b:.1f}" for a, b in zip(lo, hi, strict=True))
        print(
            f"{r['category']:<11}{r['variant']:<9}{r['instances']:>4}  "
            f"{r['joint_type']:<10}{r['joints']:>2}  {rng}"
        )
    return 0


def cmd_show(args: argparse.Namespace) -> int:
    from haoi_envs.objects import make_object
    from haoi_envs.render import render_object, save_image

    obj = make_object(args.category, args.instance, variant=args.variant)
    out = args.out or f"out/{args.category}_{args.instance}.png"
    check_output(out, overwrite=args.overwrite, what="image file")
    q = obj.joint_ranges[:, 0] + args.open * (obj.joint_ranges[:, 1] - obj.joint_ranges[:, 0])
    img = render_object(obj, q, size=args.size)
    save_image(out, img)
    d = obj.describe()
    print(f"{obj.name}: {obj.category} instance {obj.instance}, variant {obj.variant}")
    sx, sy, sz = (100 * np.asarray(obj.size_m)).tolist()
    print(f"  size {sx:.1f} x {sy:.1f} x {sz:.1f} cm")
    for spec in obj.joints:
        lo, hi = spec.range
        unit, k = ("deg", 180 / math.pi) if spec.type == "revolute" else ("cm", 100.0)
        print(
            f"  joint {spec.name}: {spec.type}, axis {np.round(spec.axis, 3).tolist()}, "
            f"origin {np.round(spec.pos, 3).tolist()} (part {spec.part}), "
            f"range {lo * k:.1f}..{hi * k:.1f} {unit}"
        )
    print(f"  graspable: {', '.join(f'{g.name} ({g.label})' for g in obj.grasp_regions)}")
    masses = d.get("masses") or d.get("mass")
    if masses is not None:
        print(f"  mass: {masses}")
    print(out)
    return 0
