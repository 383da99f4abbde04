"""Procedural cabinets: a carcass with either a hinged door (variant ``door``) or a drawer
(variant ``drawer``), each with a bar pull that stands off the front.

Sampled ranges (shared/notes/hand-and-objects.md, section B: base cabinets 87.6 H x 61 D cm,
widths 30-122; wall cabinets 30-33 D, 30-107 H; doors 19 mm thick on 35 mm cup hinges, vertical
axis at a side edge, 100-110 deg (90-170 exist); drawers on slides extending 75-100 % of their
length; pulls with 76-128 mm centres projecting ~32 mm):

- kind: base (height 80-90 cm, depth 50-61 cm) or wall (height 30-75 cm, depth 30-35 cm);
  width 30-60 cm (single door or drawer);
- panels 16-19 mm (back 8 mm) of particleboard, 650-750 kg/m^3 (10-45 kg carcass);
- door: overlay, 16-22 mm thick, hinged on the left or right side edge, opening 0 -> 95-125 deg
  (axis +-z so increasing q swings the free edge out toward +x); frictionloss
  ``0.3 + 0.1 m`` N m (a cup hinge with some drag);
- drawer: at the top, front 12-25 cm high, box depth = carcass depth - 5 cm, slide range
  0 -> 75-100 % of the box depth along +x; frictionloss ``max(1, 0.1 m g)`` N;
- bar pull: centres 76, 96, 128 or 160 mm, bar radius 5-7 mm, bar axis 26-32 mm off the front
  (a 3 cm stand-off a hand can wrap), vertical on doors near the free edge, horizontal on
  drawers.

Closed size bounds (x, y, z): 34-68 x 30-60 x 30-90 cm (x includes the pull).
"""

from __future__ import annotations

import numpy as np

from haoi_envs.objects.generators.object_generator import (
    GeneratedObject,
    ObjectGenerator,
    ParamSampler,
)
from haoi_envs.objects.generators.shapes import bar_handle, panel, panel_volume
from haoi_envs.objects.grasp_region import GraspRegion
from haoi_envs.objects.joint_physics import slide_armature, slide_friction
from haoi_envs.objects.joint_spec import JointSpec
from haoi_envs.objects.part import make_part
from haoi_envs.objects.primitive import recoloured

CARCASS_COLOURS = (
    (0.93, 0.92, 0.88, 1.0),
    (0.62, 0.45, 0.3, 1.0),
    (0.3, 0.32, 0.35, 1.0),
    (0.78, 0.7, 0.58, 1.0),
)
FRONT_COLOURS = (
    (0.95, 0.95, 0.93, 1.0),
    (0.55, 0.38, 0.25, 1.0),
    (0.45, 0.55, 0.5, 1.0),
    (0.2, 0.25, 0.35, 1.0),
)
HANDLE_KG = 0.15
HANDLE_RGBA = (0.72, 0.72, 0.75, 1.0)
SIZE_BOUNDS_M = ((0.34, 0.30, 0.30), (0.68, 0.60, 0.90))
MASS_RANGE_KG = (3.0, 60.0)
GAP = 0.002
"""Reveal between fronts and the carcass edges, metres."""


def build(s: ParamSampler, variant: str) -> GeneratedObject:
    """One cabinet of ``variant`` ``"door"`` or ``"drawer"``."""
    kind = s.choice("kind", ("base", "wall"))
    if kind == "base":
        h, d = s.uniform("height", 0.80, 0.90), s.uniform("depth", 0.50, 0.61)
    else:
        h, d = s.uniform("height", 0.30, 0.75), s.uniform("depth", 0.30, 0.35)
    w = s.uniform("width", 0.30, 0.60)
    tp = s.uniform("panel", 0.016, 0.019)
    tf = s.uniform("front_thickness", 0.016, 0.022)
    rho = s.uniform("density", 650.0, 750.0)
    centres = s.choice("pull_centres", (0.076, 0.096, 0.128, 0.160))
    bar_r = s.uniform("bar_radius", 0.005, 0.007)
    standoff = s.uniform("pull_standoff", 0.026, 0.032)
    overhang = s.uniform("pull_overhang", 0.01, 0.03)
    carcass_colour = s.choice("colour", CARCASS_COLOURS)
    front_colour = s.choice("front_colour", FRONT_COLOURS)
    handle_side = s.choice("hinge_side", ("left", "right"))
    q_door = np.radians(s.uniform("door_open_deg", 95.0, 125.0))
    hd = s.uniform("drawer_height", 0.12, 0.25)
    ext = s.uniform("slide_extension", 0.75, 1.0)

    x0, x1, y0, y1 = -d / 2, d / 2, -w / 2, w / 2
    panels = [
        ((x0, y0, 0.0), (x1, y1, tp)),  # bottom
        ((x0, y0, h - tp), (x1, y1, h)),  # top
        ((x0, y0, tp), (x1, y0 + tp, h - tp)),  # right side
        ((x0, y1 - tp, tp), (x1, y1, h - tp)),  # left side
        ((x0, y0 + tp, tp), (x0 + 0.008, y1 - tp, h - tp)),  # back
    ]
    pull = {
        "centres": centres,
        "overhang": overhang,
        "standoff": standoff,
        "bar_radius": bar_r,
        "post_radius": 0.004,
    }
    if variant == "door":
        return _door(
            s,
            panels,
            rho,
            carcass_colour,
            front_colour,
            w,
            h,
            tf,
            x1,
            kind,
            handle_side,
            pull,
            q_door,
        )
    return _drawer(s, panels, rho, carcass_colour, front_colour, w, h, d, tp, tf, x1, hd, ext, pull)


def _door(s, panels, rho, carcass_colour, front_colour, w, h, tf, x1, kind, side, pull, q_max):
    body = make_part(
        "body",
        None,
        [panel(a, b) for a, b in panels],
        rgba=carcass_colour,
        mass=rho * sum(panel_volume(a, b) for a, b in panels),
        noun="body",
    )
    sy = 1.0 if side == "left" else -1.0  # hinge on +y (left) or -y (right)
    dw = w - 2 * GAP
    # door frame: on the hinge axis at the door's back face; the door extends toward -sy
    lo, hi = (0.0, -sy * dw, GAP), (tf, 0.0, h - GAP)
    door_panel = panel(np.minimum(lo, hi), np.maximum(lo, hi))
    hz = h * (
        s.uniform("pull_height", 0.72, 0.85)
        if kind == "base"
        else s.uniform("pull_height", 0.15, 0.3)
    )
    inset = s.uniform("pull_inset", 0.035, 0.06)
    mount = np.array([tf, -sy * (dw - inset), hz])
    prims, bar = bar_handle(mount, (0, 0, 1), (1, 0, 0), **pull)
    prims = [recoloured(p, HANDLE_RGBA) for p in prims]
    m_door = rho * panel_volume(np.minimum(lo, hi), np.maximum(lo, hi)) + HANDLE_KG
    door = make_part(
        "door",
        "body",
        [door_panel, *prims],
        pos=(x1 + GAP, sy * (w / 2 - GAP), 0.0),
        rgba=front_colour,
        mass=m_door,
        noun="door",
    )
    joint = JointSpec(
        "door_hinge",
        "revolute",
        "door",
        np.array([0.0, 0.0, sy]),
        np.zeros(3),
        (0.0, float(q_max)),
        damping=0.3,
        frictionloss=0.3 + 0.1 * m_door,
        armature=0.1 * m_door * (dw * dw / 3),
    )
    half_len = pull["centres"] / 2 + pull["overhang"]
    r = pull["bar_radius"]
    regions = (
        GraspRegion.from_approach(
            "door_handle",
            "door",
            "handle",
            bar,
            (1, 0, 0),
            (half_len + 0.004, r + 0.004, r + 0.004),
            x_hint=(0, 0, 1),
        ),
        GraspRegion.from_approach(
            "door_side_edge",
            "door",
            "side edge",
            (tf / 2, -sy * (dw - 0.01), h / 2),
            (0, -sy, 0),
            (min(0.2, 0.4 * h), tf / 2 + 0.003, 0.012),
            x_hint=(0, 0, 1),
        ),
    )
    return GeneratedObject((body, door), (joint,), regions, s.params)


def _drawer(s, panels, rho, carcass_colour, front_colour, w, h, d, tp, tf, x1, hd, ext, pull):
    hd = min(hd, h - 2 * tp - 0.06)
    z_div = h - tp - hd  # divider under the drawer opening
    lower = [
        ((x1 - 0.3 * d, -w / 2 + tp, z_div - tp), (x1, w / 2 - tp, z_div)),  # divider rail
        ((x1, -w / 2 + GAP, GAP), (x1 + tf, w / 2 - GAP, z_div - GAP)),  # fixed front below
    ]
    all_panels = panels + lower
    body = make_part(
        "body",
        None,
        [panel(a, b) for a, b in all_panels],
        rgba=carcass_colour,
        mass=rho * sum(panel_volume(a, b) for a, b in all_panels),
        noun="body",
    )
    # drawer frame: at the carcass front, bottom of the opening, centred in y
    bw = w - 2 * tp - 0.026  # slide clearance 13 mm each side
    bd = d - 0.05
    bh = hd - 0.04
    t = 0.012
    parts = [
        ((0.0, -w / 2 + GAP, GAP), (tf, w / 2 - GAP, hd + tp - GAP)),  # front (overlay)
        ((-bd, -bw / 2, 0.01), (0.0, bw / 2, 0.01 + t)),  # bottom
        ((-bd, -bw / 2, 0.01 + t), (-bd + t, bw / 2, 0.01 + bh)),  # back
        ((-bd + t, -bw / 2, 0.01 + t), (0.0, -bw / 2 + t, 0.01 + bh)),  # right
        ((-bd + t, bw / 2 - t, 0.01 + t), (0.0, bw / 2, 0.01 + bh)),  # left
    ]
    mount = np.array([tf, 0.0, 0.5 * (hd + tp)])
    prims, bar = bar_handle(mount, (0, 1, 0), (1, 0, 0), **pull)
    prims = [recoloured(p, HANDLE_RGBA) for p in prims]
    m = rho * sum(panel_volume(a, b) for a, b in parts) + HANDLE_KG
    drawer = make_part(
        "drawer",
        "body",
        [panel(a, b) for a, b in parts] + prims,
        pos=(x1, 0.0, z_div),
        rgba=front_colour,
        mass=m,
        noun="drawer",
    )
    joint = JointSpec(
        "drawer_slide",
        "prismatic",
        "drawer",
        np.array([1.0, 0.0, 0.0]),
        np.zeros(3),
        (0.0, float(ext * bd)),
        damping=4.0,
        frictionloss=slide_friction(m),
        armature=slide_armature(m),
    )
    half_len = pull["centres"] / 2 + pull["overhang"]
    r = pull["bar_radius"]
    regions = (
        GraspRegion.from_approach(
            "drawer_handle",
            "drawer",
            "handle",
            bar,
            (1, 0, 0),
            (half_len + 0.004, r + 0.004, r + 0.004),
            x_hint=(0, 1, 0),
        ),
        GraspRegion.from_approach(
            "drawer_top_edge",
            "drawer",
            "top edge",
            (tf / 2, 0.0, hd + tp - GAP - 0.008),
            (0, 0, 1),
            (tf / 2 + 0.003, 0.4 * w, 0.01),
            x_hint=(1, 0, 0),
        ),
    )
    return GeneratedObject((body, drawer), (joint,), regions, s.params)


GENERATOR = ObjectGenerator("cabinet", ("door", "drawer"), build, SIZE_BOUNDS_M, MASS_RANGE_KG)
