"""Procedural eyeglasses standing upright: a frame (two rimmed lenses, bridge, endpieces) as the
base and two temples on spring-free hinges at the endpieces.

Frame: the lenses face the user (+x), the wearer's left temple is on +y. At q = 0 the temples are
folded behind the frame (along -y and +y); opening swings them back to point along -x (axes -z
for the left, +z for the right temple, near-vertical as on real frames).

Sampled ranges (shared/notes/hand-and-objects.md, section B: lens 40-62, bridge 14-24, temple
120-150 mm; frames 18 g (beta-titanium) to 30-50 g (acetate); temples 0 -> ~90 deg, spring hinges
+15-30 deg):

- lens width 40-62 mm, lens height 0.55-0.8 of the width, bridge 14-24 mm, endpiece 4-8 mm;
- rims and lens 4 mm thick (collision minimum; real rims are 2-5 mm);
- temple length 0.92-1.05 of the frame width, clipped to 120-150 mm, with a 25-40 mm ear bend
  dropping 20-35 deg (limited so the folded tips stay above the table), radius 2-2.8 mm;
- frame mass 18-50 g, each temple 12-18 % of it;
- hinge range 0 -> 85-105 deg; frictionloss 0.003-0.006 N m (temples stay where left).

Closed size bounds (x, y, z): 0.8-3.0 x 10.8-17.6 x 2.6-5.8 cm.
"""

from __future__ import annotations

import numpy as np

from haoi_envs.objects.generators.object_generator import (
    GeneratedObject,
    ObjectGenerator,
    ParamSampler,
)
from haoi_envs.objects.generators.shapes import capsule_between, panel, rounded_rect_rim
from haoi_envs.objects.grasp_region import GraspRegion
from haoi_envs.objects.joint_physics import hinge_armature
from haoi_envs.objects.joint_spec import JointSpec
from haoi_envs.objects.part import make_part
from haoi_envs.objects.primitive import recoloured

FRAME_COLOURS = (
    (0.08, 0.08, 0.1, 1.0),
    (0.45, 0.28, 0.15, 1.0),
    (0.7, 0.62, 0.4, 1.0),
    (0.55, 0.1, 0.12, 1.0),
    (0.6, 0.62, 0.66, 1.0),
)
LENS_RGBA = (0.75, 0.85, 0.9, 0.45)
SIZE_BOUNDS_M = ((0.008, 0.108, 0.026), (0.030, 0.176, 0.058))
MASS_RANGE_KG = (0.018, 0.050)
HINGE_BACK = 0.006
"""Hinge axis behind the lens plane, metres."""


def build(s: ParamSampler, variant: str) -> GeneratedObject:
    """One pair of eyeglasses (see the module docstring for the ranges)."""
    a = s.uniform("lens_width", 0.040, 0.062)
    b = a * s.uniform("lens_height_ratio", 0.55, 0.80)
    dbl = s.uniform("bridge", 0.014, 0.024)
    ew = s.uniform("endpiece", 0.004, 0.008)
    width = 2 * (dbl / 2 + a + ew)
    lt = float(np.clip(width * s.uniform("temple_to_width", 0.92, 1.05), 0.120, 0.150))
    lbend = s.uniform("bend_length", 0.025, 0.040)
    beta = np.radians(s.uniform("bend_deg", 20.0, 35.0))
    rt = s.uniform("temple_radius", 0.002, 0.0028)
    mass = s.uniform("mass", 0.018, 0.050)
    m_t = mass * s.uniform("temple_mass_fraction", 0.12, 0.18)
    q_max = np.radians(s.uniform("open_deg", 85.0, 105.0))
    fl = s.uniform("hinge_friction", 0.003, 0.006)
    colour = s.choice("colour", FRAME_COLOURS)

    rr = 0.002  # rim tube radius
    zc = b / 2 + rr  # lens centre height: rims touch the table
    y_end = dbl / 2 + a + ew  # outer end of an endpiece
    prims = []
    for sy in (1.0, -1.0):
        c = (0.0, sy * (dbl / 2 + a / 2), zc)
        prims += rounded_rect_rim(c, a / 2, b / 2, rr, (0, 1, 0), (0, 0, 1))
        lens = panel((-0.002, c[1] - a / 2, zc - b / 2), (0.002, c[1] + a / 2, zc + b / 2))
        prims.append(recoloured(lens, LENS_RGBA))
        prims.append(
            panel(
                (-HINGE_BACK - 0.003, min(sy * (dbl / 2 + a), sy * y_end), zc + 0.1 * b),
                (0.002, max(sy * (dbl / 2 + a), sy * y_end), zc + 0.45 * b),
            )
        )
    prims.append(capsule_between((0.0, -dbl / 2, zc + 0.25 * b), (0.0, dbl / 2, zc + 0.25 * b), rr))
    frame = make_part("frame", None, prims, rgba=colour, mass=mass - 2 * m_t, noun="frame")

    zh = zc + 0.275 * b  # hinge height (middle of the endpiece)
    drop = min(lbend * np.sin(beta), zh - rt - 0.001)
    lmain = lt - lbend
    parts, joints, regions = [frame], [], []
    for name, sy, dx in (("left", 1.0, -0.0035), ("right", -1.0, -0.0095)):
        # temple frame at the hinge; folded: the temple runs along -sy behind the frame
        p0 = np.array([dx, 0.0, 0.0])
        p1 = p0 + np.array([0.0, -sy * lmain, 0.0])
        run = np.sqrt(max(lbend * lbend - drop * drop, 1e-6))
        p2 = p1 + np.array([0.0, -sy * run, -drop])
        temple = make_part(
            f"temple_{name}",
            "frame",
            [capsule_between(p0, p1, rt), capsule_between(p1, p2, rt)],
            pos=(-HINGE_BACK, sy * (y_end - 0.002), zh),
            rgba=colour,
            mass=m_t,
            noun="temple",
        )
        parts.append(temple)
        joints.append(
            JointSpec(
                f"temple_{name}_hinge",
                "revolute",
                f"temple_{name}",
                np.array([0.0, 0.0, -sy]),
                np.zeros(3),
                (0.0, float(q_max)),
                damping=1e-4,
                frictionloss=fl,
                armature=hinge_armature(m_t, lt / 2, floor=2e-6),
            )
        )
        mid = p0 + 0.5 * (p1 - p0)
        regions.append(
            GraspRegion.from_approach(
                f"temple_{name}_middle",
                f"temple_{name}",
                "middle",
                mid,
                (0, 0, 1),
                (rt + 0.002, 0.2 * lmain, rt + 0.002),
                x_hint=(1, 0, 0),
            )
        )
        regions.append(
            GraspRegion.from_approach(
                f"temple_{name}_tip",
                f"temple_{name}",
                "tip",
                0.5 * (p1 + p2),
                (0, 0, 1),
                (rt + 0.002, run / 2 + rt, drop / 2 + rt + 0.002),
                x_hint=(1, 0, 0),
            )
        )
    return GeneratedObject(tuple(parts), tuple(joints), tuple(regions), s.params)


GENERATOR = ObjectGenerator("eyeglasses", ("default",), build, SIZE_BOUNDS_M, MASS_RANGE_KG)
