"""Render one instance of every articulated object category, half open, into a PNG each.

Run: ``python examples/render_objects.py --out out/objects``
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np

from haoi_envs.constants import CATEGORIES
from haoi_envs.objects import make_object
from haoi_envs.render import render_object, save_image


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--out", default="out/objects")
    p.add_argument("--instance", type=int, default=0)
    p.add_argument("--size", type=int, default=320)
    args = p.parse_args(argv)

    for category in CATEGORIES:
        obj = make_object(category, args.instance)
        lo, hi = obj.joint_ranges.T
        q = lo + 0.5 * (hi - lo)
        img = render_object(obj, q, size=args.size)
        path = os.path.join(args.out, f"{category}.png")
        save_image(path, img)
        size_cm = np.round(100 * np.asarray(obj.size_m), 1).tolist()
        print(f"{category:<11} {obj.joint_type:<10} size {size_cm} cm -> {path}")


if __name__ == "__main__":
    main()
