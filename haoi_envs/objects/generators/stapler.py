"""Procedural staplers: a base (plate, anvil, rear post) and an arm on a rear pivot.

Sampled ranges (shared/notes/hand-and-objects.md, section B: desk model 18.0 x 7.9 x 4.8 cm;
the arm opens ~150 deg to > 180 deg about a rear pivot):

- length (x) 12-20 cm; width (y) 3.0-5.5 cm; closed height 4-8 cm;
- base plate 6-12 mm thick with a 4 mm anvil at the front and a post at the rear;
- the arm's front end overhangs the base by 0-10 mm and leaves a 4-10 mm gap above the anvil
  (a finger can get under it);
- masses: arm 0.06-0.20 kg, base 0.10-0.35 kg;
- arm range 0 -> 150-180 deg about the pivot (axis -y, opening lifts the front end);
  frictionloss ``max(0.1, 1.8 m g d)`` N m.

Closed size bounds (x, y, z): 12-21 x 3.0-5.5 x 4.0-8.0 cm.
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
    (0.12, 0.12, 0.14, 1.0),
    (0.7, 0.12, 0.12, 1.0),
    (0.2, 0.3, 0.6, 1.0),
    (0.75, 0.75, 0.77, 1.0),
)
BASE_RGBA = (0.2, 0.2, 0.22, 1.0)
SIZE_BOUNDS_M = ((0.12, 0.030, 0.040), (0.21, 0.055, 0.080))
MASS_RANGE_KG = (0.16, 0.55)
ANVIL = 0.004
PIVOT_INSET = 0.012


def build(s: ParamSampler, variant: str) -> GeneratedObject:
    """One stapler (see the module docstring for the ranges)."""
    length = s.uniform("length", 0.12, 0.20)
    wd = s.uniform("width", 0.030, 0.055)
    h = s.uniform("height", 0.040, 0.080)
    tb = s.uniform("base_thickness", 0.006, 0.012)
    gap = s.uniform("gap", 0.004, 0.010)
    over = s.uniform("overhang", 0.0, 0.010)
    m_arm = s.uniform("arm_mass", 0.06, 0.20)
    m_base = s.uniform("base_mass", 0.10, 0.35)
    q_max = np.radians(s.uniform("open_deg", 150.0, 180.0))
    colour = s.choice("colour", COLOURS)

    x0, x1 = -length / 2, length / 2
    z_arm = tb + ANVIL + gap  # arm bottom
    hp = 0.5 * (z_arm + h)  # pivot height: the middle of the arm's thickness (>= h/2)
    xp = x0 + PIVOT_INSET
    base = make_part(
        "base",
        None,
        [
            panel((x0, -wd / 2, 0.0), (x1, wd / 2, tb)),
            panel((x1 - 0.035, -wd / 4, tb), (x1 - 0.012, wd / 4, tb + ANVIL)),  # anvil
            panel((x0, -wd / 2 + 0.002, tb), (x0 + 2 * PIVOT_INSET, wd / 2 - 0.002, hp)),  # post
        ],
        rgba=BASE_RGBA,
        mass=m_base,
        noun="base",
    )
    front = x1 + over - xp  # arm front end, pivot frame
    zb, zt = z_arm - hp, h - hp
    cap = 0.4 * (zt - zb)
    arm = make_part(
        "arm",
        "base",
        [
            panel((-PIVOT_INSET, -wd / 2, zt - cap), (front, wd / 2, zt)),  # top cover
            panel((-PIVOT_INSET + 0.004, -0.3 * wd, zb), (front - 0.006, 0.3 * wd, zt - cap)),
        ],
        pos=(xp, 0.0, hp),
        rgba=colour,
        mass=m_arm,
        noun="arm",
    )
    lever = front / 2
    joint = JointSpec(
        "arm_hinge",
        "revolute",
        "arm",
        np.array([0.0, -1.0, 0.0]),
        np.zeros(3),
        (0.0, float(q_max)),
        damping=0.02,
        frictionloss=hold_friction(m_arm, lever, floor=0.1),
        armature=hinge_armature(m_arm, lever),
    )
    regions = (
        GraspRegion.from_approach(
            "arm_front_end",
            "arm",
            "front end",
            (front - 0.012, 0.0, 0.5 * (zb + zt)),
            (1, 0, 0),
            (wd / 2 + 0.002, 0.5 * (zt - zb) + 0.002, 0.014),
            x_hint=(0, 1, 0),
        ),
        GraspRegion.from_approach(
            "arm_top",
            "arm",
            "top",
            (0.6 * front, 0.0, zt - 0.004),
            (0, 0, 1),
            (0.25 * front, wd / 2 + 0.002, 0.006),
            x_hint=(1, 0, 0),
        ),
    )
    return GeneratedObject((base, arm), (joint,), regions, s.params)


GENERATOR = ObjectGenerator("stapler", ("default",), build, SIZE_BOUNDS_M, MASS_RANGE_KG)
