"""Procedural dishwashers: a tub with a door hinged at the bottom front (variant ``door``), or
with the door fixed open and an upper rack on rails (variant ``rack``).

Sampled ranges (shared/notes/hand-and-objects.md, section B: 24" 59.8 W x 86 H x 64.5 D cm,
41.3 kg; 18" 44.8 x 81.4 x 57.3 cm, 32.7 kg; door revolute about a horizontal axis at the
bottom front, 0 -> 90 deg, springs keep the open door level; racks prismatic on rails):

- width 44.5-60 cm, height 81-87 cm, depth (tub) 57-65 cm; toe kick 8-11 cm;
- total mass 31-43 kg (interpolated between the 18" and 24" figures by width, +-1 kg);
- door 5-7 cm thick, 16-22 % of the mass, range 0 -> 90 deg about +y at its bottom front edge;
  a spring ``k = 2 m g d / pi`` balances gravity at 0 and 90 deg (like the real door springs)
  and frictionloss ``0.35 m g d + 1`` N m holds the residual (at most 0.21 m g d) anywhere;
- bar handle along y near the door top, 26-32 mm stand-off;
- rack: 12-20 cm high, upper position (bottom 45-52 cm above the floor), 1.5-3 kg, slide range
  0 -> 60-85 % of its depth along +x; frictionloss ``max(1.5, 0.1 m g)`` N; a front bar on
  posts 2.5 cm off the rack's front wall.

Closed size bounds (x, y, z): 63-77 x 44.5-60 x 81-87 cm (door variant); the rack variant's
open door lies in front: x 131-152 cm.
"""

from __future__ import annotations

import numpy as np

from haoi_envs.objects.generators.object_generator import (
    GeneratedObject,
    ObjectGenerator,
    ParamSampler,
)
from haoi_envs.objects.generators.shapes import bar_handle, panel
from haoi_envs.objects.grasp_region import GraspRegion
from haoi_envs.objects.joint_physics import GRAVITY, slide_armature, slide_friction
from haoi_envs.objects.joint_spec import JointSpec
from haoi_envs.objects.part import make_part
from haoi_envs.objects.primitive import Primitive, recoloured
from haoi_envs.objects.transforms import matrix_to_quat, pose_matrix, quat_from_axis_angle

BODY_COLOURS = ((0.85, 0.86, 0.87, 1.0), (0.25, 0.25, 0.27, 1.0), (0.93, 0.93, 0.92, 1.0))
DOOR_COLOURS = ((0.75, 0.76, 0.78, 1.0), (0.15, 0.15, 0.17, 1.0), (0.95, 0.95, 0.95, 1.0))
RACK_RGBA = (0.6, 0.62, 0.66, 1.0)
HANDLE_RGBA = (0.72, 0.72, 0.75, 1.0)
SIZE_BOUNDS_M = ((0.63, 0.445, 0.81), (1.52, 0.60, 0.87))
MASS_RANGE_KG = (31.0, 43.0)
WALL = 0.01
"""Tub wall thickness, metres."""


def build(s: ParamSampler, variant: str) -> GeneratedObject:
    """One dishwasher of ``variant`` ``"door"`` or ``"rack"``."""
    w = s.uniform("width", 0.445, 0.60)
    h = s.uniform("height", 0.81, 0.87)
    d = s.uniform("depth", 0.57, 0.65)
    kick = s.uniform("toe_kick", 0.08, 0.11)
    td = s.uniform("door_thickness", 0.05, 0.07)
    frac = (w - 0.448) / (0.598 - 0.448)
    mass = float(np.clip(32.7 + frac * (41.3 - 32.7) + s.uniform("mass_jitter", -1, 1), 31, 43))
    m_door = mass * s.uniform("door_mass_fraction", 0.16, 0.22)
    bar_r = s.uniform("bar_radius", 0.006, 0.009)
    standoff = s.uniform("handle_standoff", 0.026, 0.032)
    body_colour = s.choice("colour", BODY_COLOURS)
    door_colour = s.choice("door_colour", DOOR_COLOURS)
    hr = s.uniform("rack_height", 0.12, 0.20)
    zr = s.uniform("rack_z", 0.45, 0.52)
    m_rack = s.uniform("rack_mass", 1.5, 3.0)
    ext = s.uniform("rack_extension", 0.60, 0.85)

    x0, x1, y0, y1 = -d / 2, d / 2, -w / 2, w / 2
    tub = [
        panel((x0, y0, 0.0), (x1, y1, kick)),  # plinth and tub floor
        panel((x0, y0, h - WALL), (x1, y1, h)),  # top
        panel((x0, y0, kick), (x1, y0 + WALL, h - WALL)),  # right
        panel((x0, y1 - WALL, kick), (x1, y1, h - WALL)),  # left
        panel((x0, y0 + WALL, kick), (x0 + WALL, y1 - WALL, h - WALL)),  # back
    ]
    hd = h - kick - 0.004  # door height
    door_prims, bar = _door_prims(w, hd, td, bar_r, standoff)
    lever = hd / 2
    hinge = np.array([x1 + td, 0.0, kick])
    if variant == "door":
        body = make_part("body", None, tub, rgba=body_colour, mass=mass - m_door, noun="body")
        door = make_part(
            "door", "body", door_prims, pos=hinge, rgba=door_colour, mass=m_door, noun="door"
        )
        mgd = m_door * GRAVITY * lever
        joint = JointSpec(
            "door_hinge",
            "revolute",
            "door",
            np.array([0.0, 1.0, 0.0]),
            np.zeros(3),
            (0.0, float(np.pi / 2)),
            damping=1.0,
            frictionloss=0.35 * mgd + 1.0,
            armature=0.1 * m_door * lever * lever,
            stiffness=2 * mgd / np.pi,
        )
        regions = (
            GraspRegion.from_approach(
                "door_handle",
                "door",
                "handle",
                bar,
                (1, 0, 0),
                (0.35 * w + 0.004, bar_r + 0.004, bar_r + 0.004),
                x_hint=(0, 1, 0),
            ),
            GraspRegion.from_approach(
                "door_top_edge",
                "door",
                "top edge",
                (-td / 2, 0.0, hd - 0.008),
                (0, 0, 1),
                (td / 2 + 0.003, 0.4 * w, 0.01),
                x_hint=(1, 0, 0),
            ),
        )
        return GeneratedObject((body, door), (joint,), regions, s.params)

    # rack variant: the door is part of the base, open flat (90 deg about +y at the hinge)
    open_pose = pose_matrix(hinge) @ pose_matrix(
        np.zeros(3), quat_from_axis_angle((0, 1, 0), np.pi / 2)
    )
    open_door = [_moved(p, open_pose) for p in door_prims]
    rw = w - 2 * WALL - 0.03
    rd = d - 2 * WALL - 0.04
    rails = [
        panel(
            (x0 + WALL, sy * (w / 2 - WALL) - (sy > 0) * 0.02, zr - 0.012),
            (x1, sy * (w / 2 - WALL) + (sy < 0) * 0.02, zr),
        )
        for sy in (1.0, -1.0)
    ]
    body = make_part(
        "body", None, tub + rails + open_door, rgba=body_colour, mass=mass - m_rack, noun="body"
    )
    rack_prims, rack_bar = _rack_prims(rw, rd, hr)
    rack = make_part(
        "rack",
        "body",
        rack_prims,
        pos=(x1 - 0.01, 0.0, zr),
        rgba=RACK_RGBA,
        mass=m_rack,
        noun="rack",
    )
    joint = JointSpec(
        "rack_slide",
        "prismatic",
        "rack",
        np.array([1.0, 0.0, 0.0]),
        np.zeros(3),
        (0.0, float(ext * rd)),
        damping=5.0,
        frictionloss=slide_friction(m_rack, floor=1.5),
        armature=slide_armature(m_rack),
    )
    regions = (
        GraspRegion.from_approach(  # the bar and the front wall behind it (where fingers wrap)
            "rack_front_bar",
            "rack",
            "front bar",
            (0.5 * (rack_bar[0] - 0.004), 0.0, rack_bar[2]),
            (1, 0, 0),
            (0.3 * rw + 0.004, 0.025, 0.5 * (rack_bar[0] + 0.004) + 0.007),
            x_hint=(0, 1, 0),
        ),
        GraspRegion.from_approach(
            "rack_side_rim",
            "rack",
            "side edge",
            (-0.3 * rd, rw / 2 - 0.002, hr - 0.01),
            (0, 1, 0),
            (0.25 * rd, 0.02, 0.008),
            x_hint=(1, 0, 0),
        ),
    )
    return GeneratedObject((body, rack), (joint,), regions, s.params)


def _door_prims(w, hd, td, bar_r, standoff):
    """Door in its hinge frame (axis along y at the bottom front edge; the door is x <= 0)."""
    prims = [panel((-td, -w / 2 + 0.002, 0.0), (0.0, w / 2 - 0.002, hd))]
    handle, bar = bar_handle(
        (0.0, 0.0, hd - 0.05),
        (0, 1, 0),
        (1, 0, 0),
        centres=0.6 * w,
        overhang=0.05 * w,
        standoff=standoff,
        bar_radius=bar_r,
        post_radius=0.005,
    )
    return prims + [recoloured(p, HANDLE_RGBA) for p in handle], bar


def _rack_prims(rw, rd, hr):
    """Rack in its frame (front-bottom-centre at the origin; the rack is x <= 0)."""
    t = 0.004
    prims = [
        panel((-rd, -rw / 2, 0.0), (0.0, rw / 2, t)),  # floor grid
        panel((-rd, -rw / 2, t), (-rd + t, rw / 2, hr)),  # back
        panel((-rd + t, -rw / 2, t), (0.0, -rw / 2 + t, hr)),  # right
        panel((-rd + t, rw / 2 - t, t), (0.0, rw / 2, hr)),  # left
        panel((-t, -rw / 2 + t, t), (0.0, rw / 2 - t, 0.6 * hr)),  # low front wall
    ]
    bar_prims, bar = bar_handle(
        (0.0, 0.0, 0.45 * hr),
        (0, 1, 0),
        (1, 0, 0),
        centres=0.5 * rw,
        overhang=0.05 * rw,
        standoff=0.025,
        bar_radius=0.005,
        post_radius=0.004,
    )
    return prims + bar_prims, bar


def _moved(prim: Primitive, pose: np.ndarray) -> Primitive:
    """``prim`` re-expressed after moving its frame by ``pose``."""
    t = pose @ prim.pose
    return Primitive(prim.kind, prim.size, t[:3, 3], matrix_to_quat(t[:3, :3]), rgba=prim.rgba)


GENERATOR = ObjectGenerator("dishwasher", ("door", "rack"), build, SIZE_BOUNDS_M, MASS_RANGE_KG)
