"""Procedural scissors lying flat: a static half (blade, shank, finger ring, pivot screw) as the
base and a moving half (blade, shank, finger ring) on a vertical pivot.

Frame: the scissors lie in the xy plane with the finger rings toward the user (+x) and the blade
tips away (-x); the moving blade lies on top of the static one.

Sampled ranges (shared/notes/hand-and-objects.md, section B: 11-21 cm overall, blades < 15 cm,
loops >~ 25 mm; the opening range is not in the notes):

- overall length 11-21 cm, 50-62 % of it blade (at most 14 cm); blade width 10-18 mm, each
  blade 4 mm thick (the minimum collision thickness; real blades are ~2 mm);
- finger-ring inner diameter 22-32 mm, ring tube radius 2.5-4 mm;
- mass 40-150 g, half of it in each half;
- pivot range 0 -> 45-70 deg about +z (the rings and the blades spread);
  frictionloss 0.01-0.03 N m (a snug pivot screw).

Closed size bounds (x, y, z): 11-23 x 5.5-10.5 x 0.8-1.2 cm.
"""

from __future__ import annotations

import numpy as np

from haoi_envs.objects.generators.object_generator import (
    GeneratedObject,
    ObjectGenerator,
    ParamSampler,
)
from haoi_envs.objects.generators.shapes import box_between, panel, ring
from haoi_envs.objects.grasp_region import GraspRegion
from haoi_envs.objects.joint_physics import hinge_armature
from haoi_envs.objects.joint_spec import JointSpec
from haoi_envs.objects.part import make_part
from haoi_envs.objects.primitive import cylinder, recoloured

HANDLE_COLOURS = (
    (0.85, 0.35, 0.1, 1.0),
    (0.1, 0.1, 0.12, 1.0),
    (0.15, 0.4, 0.75, 1.0),
    (0.6, 0.1, 0.5, 1.0),
)
BLADE_RGBA = (0.8, 0.8, 0.82, 1.0)
SIZE_BOUNDS_M = ((0.11, 0.055, 0.008), (0.23, 0.105, 0.012))
MASS_RANGE_KG = (0.04, 0.15)
BLADE_T = 0.004
"""Blade thickness, metres."""


def _half(length_blade, blade_w, length_handle, ring_r, tube, ring_y, z0, tip_side):
    """Primitives of one half in its frame (pivot at the origin), blade slab at z0..z0+BLADE_T."""
    zc = z0 + BLADE_T / 2
    prims = [
        panel((-0.55 * length_blade, -blade_w / 2, z0), (0.012, blade_w / 2, z0 + BLADE_T)),
        # the narrower tip: the half of the blade on the cutting side
        panel(
            (-length_blade, min(0.0, tip_side * blade_w / 2), z0),
            (-0.55 * length_blade + 0.002, max(0.0, tip_side * blade_w / 2), z0 + BLADE_T),
        ),
    ]
    prims = [recoloured(p, BLADE_RGBA) for p in prims]
    centre = np.array([length_handle - ring_r - tube, ring_y, tube])
    shank_end = centre - np.array([ring_r, 0.0, 0.0])
    prims.append(box_between((0.0, 0.0, zc), (shank_end[0], shank_end[1], tube), 0.008, BLADE_T))
    prims += ring(centre, (0, 0, 1), ring_r, tube, segments=10, x_hint=(1, 0, 0))
    return prims, centre


def build(s: ParamSampler, variant: str) -> GeneratedObject:
    """One pair of scissors (see the module docstring for the ranges)."""
    total = s.uniform("length", 0.11, 0.21)
    lb = min(0.14, total * s.uniform("blade_fraction", 0.50, 0.62))
    lh = total - lb
    bw = s.uniform("blade_width", 0.010, 0.018)
    inner = s.uniform("ring_inner_diameter", 0.022, 0.032)
    tube = s.uniform("ring_tube_radius", 0.0025, 0.004)
    mass = s.uniform("mass", 0.04, 0.15)
    q_max = np.radians(s.uniform("open_deg", 45.0, 70.0))
    fl = s.uniform("pivot_friction", 0.01, 0.03)
    colour = s.choice("colour", HANDLE_COLOURS)

    ring_r = inner / 2 + tube  # tube centre-line radius
    ring_y = ring_r + tube + 0.002
    static, c_static = _half(lb, bw, lh, ring_r, tube, -ring_y, 0.0, -1.0)
    static.append(
        recoloured(cylinder(0.004, BLADE_T + 0.0005, (0.0, 0.0, BLADE_T)), BLADE_RGBA)
    )  # pivot screw
    moving, c_moving = _half(lb, bw, lh, ring_r, tube, ring_y, BLADE_T, 1.0)
    base = make_part("static_blade", None, static, rgba=colour, mass=mass / 2, noun="blade")
    blade = make_part("blade", "static_blade", moving, rgba=colour, mass=mass / 2, noun="blade")
    lever = 0.5 * total
    joint = JointSpec(
        "pivot",
        "revolute",
        "blade",
        np.array([0.0, 0.0, 1.0]),
        np.zeros(3),
        (0.0, float(q_max)),
        damping=0.002,
        frictionloss=fl,
        armature=hinge_armature(mass / 2, 0.5 * lever),
    )
    half_ring = ring_r + tube + 0.002
    regions = (
        GraspRegion.from_approach(
            "blade_finger_ring",
            "blade",
            "finger ring",
            c_moving,
            (0, 0, 1),
            (half_ring, half_ring, tube + 0.002),
            x_hint=(1, 0, 0),
        ),
        GraspRegion.from_approach(
            "blade_tip",
            "blade",
            "tip",
            (-lb + 0.012, 0.0, BLADE_T * 1.5),
            (0, 0, 1),
            (0.014, bw / 2 + 0.002, BLADE_T / 2 + 0.002),
            x_hint=(1, 0, 0),
        ),
        GraspRegion.from_approach(
            "static_finger_ring",
            "static_blade",
            "finger ring",
            c_static,
            (0, 0, 1),
            (half_ring, half_ring, tube + 0.002),
            x_hint=(1, 0, 0),
        ),
    )
    return GeneratedObject((base, blade), (joint,), regions, s.params)


GENERATOR = ObjectGenerator("scissors", ("default",), build, SIZE_BOUNDS_M, MASS_RANGE_KG)
