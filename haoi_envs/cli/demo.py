"""``haoi demo``: make every MANO-like environment, act in it, and picture each category."""

from __future__ import annotations

import argparse
import os

import numpy as np

from haoi_envs.constants import CATEGORIES


def register(subparsers) -> None:
    """Adds ``demo``."""
    p = subparsers.add_parser(
        "demo", help="render each category's object with the MANO-like hand beside it"
    )
    p.add_argument("--out", default="out/demo", help="output folder")
    p.add_argument("--steps", type=int, default=20, help="random-policy steps before the picture")
    p.add_argument("--size", type=int, default=360, help="image width and height, pixels")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--categories", nargs="+", default=list(CATEGORIES), metavar="CATEGORY")
    p.set_defaults(func=cmd_demo)


def cmd_demo(args: argparse.Namespace) -> int:
    import gymnasium as gym
    from tqdm import tqdm

    import haoi_envs  # noqa: F401  (registers the ids)
    from haoi_envs.envs.registration import env_id
    from haoi_envs.errors import check_choice
    from haoi_envs.render import save_image

    for c in args.categories:
        check_choice("category", c, CATEGORIES)
    os.makedirs(args.out, exist_ok=True)
    images, rows = [], []
    for c in tqdm(args.categories, desc="categories", unit="env"):
        env = gym.make(env_id(c), render_mode="rgb_array", width=args.size, height=args.size)
        obs, info = env.reset(seed=args.seed)
        env.action_space.seed(args.seed)
        total = 0.0
        for _ in range(args.steps):
            a = 0.3 * env.action_space.sample()
            obs, r, term, trunc, info = env.step(a)
            total += r
        img = env.render()
        save_image(os.path.join(args.out, f"{c}.png"), img)
        images.append(img)
        rows.append((env_id(c), info["instruction"], total, obs.shape[0]))
        env.close()
    gallery = _gallery(images, args.categories)
    path = os.path.join(args.out, "gallery.png")
    save_image(path, gallery)
    print(f"{'environment':<30}{'obs':>5}  {'return':>8}  instruction")
    for i, instr, ret, dim in rows:
        print(f"{i:<30}{dim:>5}  {ret:>8.2f}  {instr}")
    print(path)
    return 0


def _gallery(images: list[np.ndarray], labels: list[str], cols: int = 4) -> np.ndarray:
    """Tiles images into a grid with a label under each (uint8 RGB)."""
    from PIL import Image, ImageDraw

    h, w = images[0].shape[:2]
    rows = (len(images) + cols - 1) // cols
    label_h = 22
    canvas = Image.new("RGB", (cols * w, rows * (h + label_h)), (255, 255, 255))
    draw = ImageDraw.Draw(canvas)
    for k, (img, lab) in enumerate(zip(images, labels, strict=True)):
        x, y = (k % cols) * w, (k // cols) * (h + label_h)
        canvas.paste(Image.fromarray(img), (x, y))
        draw.text((x + 8, y + h + 4), lab, fill=(20, 20, 20))
    return np.asarray(canvas)
