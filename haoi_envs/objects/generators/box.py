"""Procedural lidded boxes (desk boxes and totes): an open-top body and a lid hinged on the rear
long top edge.

Sampled ranges (shared/notes/hand-and-objects.md, section B: ~4:3 footprint totes
61x46x36 .. 81x61x66 cm, lid revolute on a long top edge; desk-size boxes 15-60 cm added):

- width (y, the long side with the hinge) 15-60 cm; depth (x) 0.6-0.85 of the width;
  body height 0.45-0.9 of the depth, clipped to 6-45 cm;
- wall thickness 4-8 mm; lid thickness 4-8 mm; 1 mm gap between the walls and the closed lid;
- the lid overhangs the sides by 2-6 mm and the front by 8-15 mm (a lip a finger can hook);
- material density 600-950 kg/m^3 (cardboard, wood, polypropylene): 0.1-5 kg in total;
- lid range 0 -> 100-135 deg about the rear top edge (axis -y); frictionloss
  ``max(0.05, 1.8 m g d)`` N m (holds the lid at any angle).

Closed size bounds (x, y, z): 9.8-52.5 x 15.4-61.2 x 6.5-45.9 cm.
"""

from __future__ import annotations

import numpy as np

from haoi_envs.objects.generators.object_generator import (
    GeneratedObject,
    ObjectGenerator,
    ParamSampler,
)
from haoi_envs.objects.generators.shapes import panel, panel_volume
from haoi_envs.objects.grasp_region import GraspRegion
from haoi_envs.objects.joint_physics import hinge_armature, hold_friction
from haoi_envs.objects.joint_spec import JointSpec
from haoi_envs.objects.part import make_part

COLOURS = (
    (0.72, 0.56, 0.38, 1.0),
    (0.2, 0.35, 0.65, 1.0),
    (0.85, 0.85, 0.82, 1.0),
    (0.25, 0.45, 0.3, 1.0),
    (0.6, 0.2, 0.2, 1.0),
)
SIZE_BOUNDS_M = ((0.098, 0.154, 0.065), (0.525, 0.612, 0.459))
MASS_RANGE_KG = (0.05, 6.0)
GAP = 0.001


def build(s: ParamSampler, variant: str) -> GeneratedObject:
    """One lidded box (see the module docstring for the ranges)."""
    w = s.uniform("width", 0.15, 0.60)
    d = w * s.uniform("depth_ratio", 0.6, 0.85)
    h = float(np.clip(d * s.uniform("height_ratio", 0.45, 0.9), 0.06, 0.45))
    tw = s.uniform("wall", 0.004, 0.008)
    tl = s.uniform("lid_thickness", 0.004, 0.008)
    side = s.uniform("side_overhang", 0.002, 0.006)
    front = s.uniform("front_lip", 0.008, 0.015)
    rho = s.uniform("density", 600.0, 950.0)
    q_max = np.radians(s.uniform("open_deg", 100.0, 135.0))
    body_colour = s.choice("colour", COLOURS)
    lid_colour = s.choice("lid_colour", (body_colour, *COLOURS[:2]))

    x0, x1, y0, y1 = -d / 2, d / 2, -w / 2, w / 2
    panels = [
        ((x0, y0, 0.0), (x1, y1, tw)),  # bottom
        ((x1 - tw, y0, tw), (x1, y1, h)),  # front wall
        ((x0, y0, tw), (x0 + tw, y1, h)),  # back wall
        ((x0 + tw, y0, tw), (x1 - tw, y0 + tw, h)),  # right wall
        ((x0 + tw, y1 - tw, tw), (x1 - tw, y1, h)),  # left wall
    ]
    body = make_part(
        "body",
        None,
        [panel(a, b) for a, b in panels],
        rgba=body_colour,
        mass=rho * sum(panel_volume(a, b) for a, b in panels),
        noun="body",
    )
    ld = d + front  # lid depth from the hinge
    lw = w / 2 + side
    lid_lo, lid_hi = (0.0, -lw, 0.0), (ld, lw, tl)
    m_lid = rho * panel_volume(lid_lo, lid_hi)
    lid = make_part(
        "lid",
        "body",
        [panel(lid_lo, lid_hi)],
        pos=(x0, 0.0, h + GAP),
        rgba=lid_colour,
        mass=m_lid,
        noun="lid",
    )
    joint = JointSpec(
        "lid_hinge",
        "revolute",
        "lid",
        np.array([0.0, -1.0, 0.0]),
        np.zeros(3),
        (0.0, float(q_max)),
        damping=0.05 + 0.1 * m_lid,
        frictionloss=hold_friction(m_lid, ld / 2, floor=0.05),
        armature=hinge_armature(m_lid, ld / 2),
    )
    edge = min(0.015, front + 0.006)
    corner = min(0.02, 0.2 * w)
    regions = (
        GraspRegion.from_approach(
            "lid_front_edge",
            "lid",
            "front edge",
            (ld - edge, 0.0, tl / 2),
            (1, 0, 0),
            (lw - 1.5 * corner, tl / 2 + 0.002, edge),
            x_hint=(0, 1, 0),
        ),
        *(
            GraspRegion.from_approach(
                f"lid_corner_{name}",
                "lid",
                "corner",
                (ld - 0.7 * corner, sy * (lw - 0.7 * corner), tl / 2),
                (1, sy, 0),
                (tl / 2 + 0.002, corner, corner),
                x_hint=(0, 0, 1),
            )
            for name, sy in (("left", 1.0), ("right", -1.0))
        ),
    )
    return GeneratedObject((body, lid), (joint,), regions, s.params)


GENERATOR = ObjectGenerator("box", ("default",), build, SIZE_BOUNDS_M, MASS_RANGE_KG)
