"""Composite shapes for the procedural generators: panels, bars between points, handles, rings.

All helpers return :class:`~haoi_envs.objects.primitive.Primitive` lists in the part frame.
``MIN_THICKNESS`` is the thinnest collision dimension any generated primitive may have, so
MuJoCo contacts on thin parts stay stable.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from haoi_envs.objects.primitive import Primitive, box, capsule, cylinder
from haoi_envs.objects.transforms import frame_from_z, matrix_to_quat

MIN_THICKNESS = 0.004
"""Thinnest dimension (box side, cylinder/capsule diameter) of a generated primitive, metres."""


def panel(lo: ArrayLike, hi: ArrayLike) -> Primitive:
    """An axis-aligned box spanning the corners ``lo`` and ``hi`` (3,) metres."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return box((hi - lo) / 2.0, (hi + lo) / 2.0)


def panel_volume(lo: ArrayLike, hi: ArrayLike) -> float:
    """Volume of :func:`panel` ``(lo, hi)``, m^3."""
    return float(np.prod(np.asarray(hi, float) - np.asarray(lo, float)))


def quat_z_to(direction: ArrayLike, x_hint: ArrayLike | None = None) -> np.ndarray:
    """Quaternion turning local z onto ``direction``."""
    return matrix_to_quat(frame_from_z(direction, x_hint))


def capsule_between(p0: ArrayLike, p1: ArrayLike, radius: float) -> Primitive:
    """A capsule whose segment runs from ``p0`` to ``p1`` (caps beyond the ends)."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    return capsule(radius, np.linalg.norm(d) / 2.0, (p0 + p1) / 2.0, quat_z_to(d))


def cylinder_between(p0: ArrayLike, p1: ArrayLike, radius: float) -> Primitive:
    """A cylinder from ``p0`` to ``p1``."""
    p0, p1 = np.asarray(p0, float), np.asarray(p1, float)
    d = p1 - p0
    return cylinder(radius, np.linalg.norm(d) / 2.0, (p0 + p1) / 2.0, quat_z_to(d))


def box_between(
    p0: ArrayLike, p1: ArrayLike, width: float, thickness: float, up: ArrayLike = (0.0, 0.0, 1.0)
) -> Primitive:
    """A box whose long axis runs from ``p0`` to ``p1``; ``thickness`` along ``up``."""
    p0, p1, up = np.asarray(p0, float), np.asarray(p1, float), np.asarray(up, float)
    d = p1 - p0
    length = float(np.linalg.norm(d))
    rot = frame_from_z(d, up)  # local z along the bar, local x along up
    half = (thickness / 2.0, width / 2.0, length / 2.0)
    return box(half, (p0 + p1) / 2.0, matrix_to_quat(rot))


def bar_handle(
    mount: ArrayLike,
    along: ArrayLike,
    out: ArrayLike,
    centres: float,
    overhang: float,
    standoff: float,
    bar_radius: float,
    post_radius: float,
) -> tuple[list[Primitive], np.ndarray]:
    """A bar pull: a round bar held off a surface by two posts.

    Args:
        mount: ``(3,)`` point on the surface under the bar's middle.
        along: ``(3,)`` unit direction of the bar.
        out: ``(3,)`` unit surface normal (the bar stands off along it).
        centres: distance between the two posts, metres.
        overhang: bar length beyond each post, metres.
        standoff: surface to bar axis, metres.
        bar_radius, post_radius: metres.

    Returns:
        The primitives and the ``(3,)`` centre of the bar.
    """
    mount, along, out = (np.asarray(v, float) for v in (mount, along, out))
    centre = mount + standoff * out
    half = centres / 2.0 + overhang
    prims = [cylinder_between(centre - half * along, centre + half * along, bar_radius)]
    for s in (-1.0, 1.0):
        foot = mount + s * centres / 2.0 * along - 0.002 * out  # slightly into the surface
        prims.append(cylinder_between(foot, centre + s * centres / 2.0 * along, post_radius))
    return prims, centre


def ring(
    centre: ArrayLike,
    normal: ArrayLike,
    radius: float,
    tube: float,
    segments: int = 10,
    x_hint: ArrayLike | None = None,
) -> list[Primitive]:
    """A closed ring of capsules around a circle.

    Args:
        centre: ``(3,)`` ring centre.
        normal: ``(3,)`` ring axis.
        radius: radius of the tube's centre line, metres.
        tube: tube (capsule) radius, metres.
        segments: capsules around the ring.
        x_hint: direction of the first vertex.
    """
    rot = frame_from_z(normal, x_hint)
    c = np.asarray(centre, float)
    ang = 2 * np.pi * np.arange(segments + 1) / segments
    pts = [c + radius * (np.cos(a) * rot[:, 0] + np.sin(a) * rot[:, 1]) for a in ang]
    return [capsule_between(pts[k], pts[k + 1], tube) for k in range(segments)]


def rounded_rect_rim(
    centre: ArrayLike,
    half_w: float,
    half_h: float,
    tube: float,
    axis_w: ArrayLike,
    axis_h: ArrayLike,
) -> list[Primitive]:
    """A rectangular rim of four capsules (e.g. a spectacle lens rim) in the plane of
    ``axis_w`` (width) and ``axis_h`` (height) around ``centre``."""
    c, aw, ah = (np.asarray(v, float) for v in (centre, axis_w, axis_h))
    corners = [
        c + sw * half_w * aw + sh * half_h * ah for sw, sh in ((-1, -1), (1, -1), (1, 1), (-1, 1))
    ]
    return [capsule_between(corners[k], corners[(k + 1) % 4], tube) for k in range(4)]


def min_thickness(prim: Primitive) -> float:
    """The thinnest dimension of a primitive (box side or diameter), metres."""
    if prim.kind == "box":
        return float(2.0 * prim.size.min())
    if prim.kind in ("cylinder", "capsule", "sphere"):
        return float(2.0 * prim.size[0])
    return float("inf")
