"""Procedural laptops: a base and a screen (lid) on a revolute hinge at the base's rear edge.

Sampled ranges (shared/notes/hand-and-objects.md, section B: 15.6" laptops 34-37 x 24-27 x
1.8-3.0 cm, 1.6-2.5 kg; 13" Air 1.13 cm, 1.24 kg; lid opens 0 -> ~150-180 deg):

- width (y) 29-37 cm; depth (x) 0.66-0.76 of the width, clipped to 20-27 cm;
- base thickness 0.8-2.0 cm, screen (lid) thickness 0.4-0.8 cm, closed gap 0.5-1.5 mm, so the
  closed thickness is 1.3-3.0 cm;
- the screen overhangs the base's front edge by 4-8 mm (a lip a finger can hook);
- total mass 1.1-2.5 kg, 28-38 % of it in the screen;
- hinge range 0 -> 130-165 deg about the base's rear top edge, axis -y (opening lifts the front);
  frictionloss ``max(0.8, 1.8 m g d)`` N m (0.8-2.2 N m: holds the screen at any angle).

Closed size bounds (x, y, z): 20.4-27.8 x 29-37 x 1.3-3.0 cm.
"""

from __future__ import annotations

import numpy as np

from haoi_envs.objects.generators.object_generator import (
    GeneratedObject,
    ObjectGenerator,
    ParamSampler,
)
from haoi_envs.objects.generators.shapes import panel
from haoi_envs.objects.grasp_region import GraspRegion
from haoi_envs.objects.joint_physics import hinge_armature, hold_friction
from haoi_envs.objects.joint_spec import JointSpec
from haoi_envs.objects.part import make_part

COLOURS = (
    (0.55, 0.56, 0.58, 1.0),
    (0.18, 0.18, 0.2, 1.0),
    (0.78, 0.78, 0.8, 1.0),
    (0.35, 0.38, 0.45, 1.0),
)
SIZE_BOUNDS_M = ((0.200, 0.29, 0.013), (0.278, 0.37, 0.0305))
MASS_RANGE_KG = (1.1, 2.5)


def build(s: ParamSampler, variant: str) -> GeneratedObject:
    """One laptop (see the module docstring for the ranges)."""
    w = s.uniform("width", 0.29, 0.37)
    d = float(np.clip(w * s.uniform("depth_ratio", 0.66, 0.76), 0.20, 0.27))
    tb = s.uniform("base_thickness", 0.008, 0.020)
    tl = s.uniform("screen_thickness", 0.004, 0.008)
    gap = s.uniform("gap", 0.0005, 0.0015)
    lip = s.uniform("lip", 0.004, 0.008)
    mass = s.uniform("mass", 1.1, 2.5)
    m_lid = mass * s.uniform("screen_mass_fraction", 0.28, 0.38)
    q_max = np.radians(s.uniform("open_deg", 130.0, 165.0))
    colour = s.choice("colour", COLOURS)

    base = make_part(
        "base",
        None,
        [panel((-d / 2, -w / 2, 0.0), (d / 2, w / 2, tb))],
        rgba=colour,
        mass=mass - m_lid,
        noun="base",
    )
    depth_lid = d + lip
    lid = make_part(
        "screen",
        "base",
        [panel((0.0, -w / 2, 0.0), (depth_lid, w / 2, tl))],
        pos=(-d / 2, 0.0, tb + gap),
        rgba=colour,
        mass=m_lid,
        noun="screen",
    )
    lever = depth_lid / 2
    joint = JointSpec(
        "screen_hinge",
        "revolute",
        "screen",
        np.array([0.0, -1.0, 0.0]),
        np.zeros(3),
        (0.0, float(q_max)),
        damping=0.05,
        frictionloss=hold_friction(m_lid, lever, floor=0.8),
        armature=hinge_armature(m_lid, lever),
    )
    edge = 0.012
    regions = (
        GraspRegion.from_approach(
            "screen_front_edge",
            "screen",
            "front edge",
            (depth_lid - edge, 0.0, tl / 2),
            (1, 0, 0),
            (w / 2 - 0.035, tl / 2 + 0.002, edge),
            x_hint=(0, 1, 0),
        ),
        *(
            GraspRegion.from_approach(
                f"screen_corner_{side}",
                "screen",
                "corner",
                (depth_lid - 0.015, sy * (w / 2 - 0.015), tl / 2),
                (1, sy, 0),
                (tl / 2 + 0.002, 0.02, 0.02),
                x_hint=(0, 0, 1),
            )
            for side, sy in (("left", 1.0), ("right", -1.0))
        ),
    )
    return GeneratedObject((base, lid), (joint,), regions, s.params)


GENERATOR = ObjectGenerator("laptop", ("default",), build, SIZE_BOUNDS_M, MASS_RANGE_KG)
