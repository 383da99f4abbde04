"""``haoi objects gallery``: make every MANO-like environment, act in it, and picture each
category."""

from __future__ import annotations

import argparse
import os
import textwrap

import numpy as np

from haoi_envs.cli.outputs import add_overwrite_argument, check_output, make_dirs
from haoi_envs.constants import CATEGORIES


def add_parser(sub) -> None:
    """Adds ``objects gallery`` to the ``objects`` subparsers."""
    p = sub.add_parser(
        "gallery", help="render each category's object with the MANO-like hand beside it"
    )
    p.add_argument(
        "--out", default="out/gallery", help="output folder (CATEGORY.png each, and gallery.png)"
    )
    p.add_argument("--steps", type=int, default=20, help="random-policy steps before the picture")
    p.add_argument("--size", type=int, default=360, help="image width and height, pixels")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--categories", nargs="+", default=list(CATEGORIES), metavar="CATEGORY")
    add_overwrite_argument(p, "existing pictures in the folder")
    p.set_defaults(func=cmd_gallery)


def cmd_gallery(args: argparse.Namespace) -> int:
    import gymnasium as gym
    from tqdm import tqdm

    import haoi_envs  # noqa: F401  (registers the ids)
    from haoi_envs.envs.registration import env_id
    from haoi_envs.errors import check_choice
    from haoi_envs.render import save_image

    for c in args.categories:
        check_choice("category", c, CATEGORIES)
    for name in [*args.categories, "gallery"]:
        check_output(os.path.join(args.out, f"{name}.png"), overwrite=args.overwrite,
                     what="picture")  # fmt: skip
    make_dirs(args.out, "output folder")
    images, rows = [], []
    for c in tqdm(args.categories, desc="categories", unit="env"):
        env = gym.make(env_id(c), render_mode="rgb_array", width=args.size, height=args.size)
        obs, info = env.reset(seed=args.seed)
        env.action_space.seed(args.seed)
        total = 0.0
        for _ in range(args.steps):
            a = 0.3 * env.action_space.sample()
            obs, r, term, trunc, info = env.step(a)
            total += float(r)
        img = np.asarray(env.render())  # rgb_array mode: one (H, W, 3) frame
        save_image(os.path.join(args.out, f"{c}.png"), img)
        images.append(img)
        rows.append((env_id(c), info["instruction"], total, obs.shape[0]))
        env.close()
    note = (
        f"haoi objects gallery: {len(images)} categories with the MANO-like hand "
        f"(haoi_envs/<Category>-MANO-v0), each after {args.steps} random-policy steps, "
        f"seed {args.seed}."
    )
    gallery = _gallery(images, args.categories, note)
    path = os.path.join(args.out, "gallery.png")
    save_image(path, gallery)
    print(f"{'environment':<30}{'obs':>5}  {'return':>8}  instruction")
    for i, instr, ret, dim in rows:
        print(f"{i:<30}{dim:>5}  {ret:>8.2f}  {instr}")
    print(path)
    return 0


MAX_GALLERY_COLUMNS = 4
"""The most pictures a row of the gallery."""


def gallery_columns(n: int, max_cols: int = MAX_GALLERY_COLUMNS) -> int:
    """Columns of a gallery of ``n`` pictures: one row up to ``max_cols``, else 3 to
    ``max_cols`` columns with the fewest cells left over in the last row, then the most columns
    (7 pictures: 4 columns, one cell left for the note)."""
    if n <= max_cols:
        return max(n, 1)
    return min(range(3, max_cols + 1), key=lambda c: (-n % c, -c))


def _gallery(images: list[np.ndarray], labels: list[str], note: str = "") -> np.ndarray:
    """Tiles images into a grid with a label under each (uint8 RGB).

    The cells a last row leaves empty hold one tile with ``note`` (what the pictures show), so
    the grid has no blank cell.

    Args:
        images: (H, W, 3) uint8 pictures, all one size.
        labels: one caption per picture.
        note: text of the tile that fills the rest of the last row.

    Returns:
        (rows * (H + label), cols * W, 3) uint8 image.
    """
    from PIL import Image, ImageDraw, ImageFont

    h, w = images[0].shape[:2]
    cols = gallery_columns(len(images))
    rows = (len(images) + cols - 1) // cols
    label_h = 22
    canvas = Image.new("RGB", (cols * w, rows * (h + label_h)), (255, 255, 255))
    draw = ImageDraw.Draw(canvas)
    for k, (img, lab) in enumerate(zip(images, labels, strict=True)):
        x, y = (k % cols) * w, (k // cols) * (h + label_h)
        canvas.paste(Image.fromarray(img), (x, y))
        draw.text((x + 8, y + h + 4), lab, fill=(20, 20, 20))
    left = rows * cols - len(images)
    if left:
        x, y = (cols - left) * w, (rows - 1) * (h + label_h)
        draw.rectangle([x, y, cols * w - 1, y + h + label_h - 1], fill=(236, 241, 247))
        size = max(11, w // 20)
        try:
            font = ImageFont.load_default(size=size)
        except TypeError:  # Pillow < 10.1
            font = ImageFont.load_default()
        chars = max(16, int((left * w - 24) / (0.55 * size)))
        text = "\n".join(textwrap.wrap(note, chars, break_long_words=False))
        draw.multiline_text((x + 12, y + 12), text, fill=(40, 40, 40), font=font, spacing=4)
    return np.asarray(canvas)
