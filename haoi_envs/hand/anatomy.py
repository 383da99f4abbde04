"""Adult mean proportions of the MANO-like hand and the 10 shape parameters that vary them.

All numbers come from ``shared/notes/hand-and-objects.md`` (A1-A3) and are in metres, in the hand
frame of :mod:`haoi_envs.constants` (origin at the wrist joint centre, x toward the middle MCP, z
dorsal, y toward the thumb; right hand). The rest pose is the flat hand: every joint lies in the
x-y plane except the thumb, which is tilted slightly palmar.

Skeleton (Buchholz et al. 1992 joint-centre coefficients):

* knuckles (MCPs, thumb CMC): distal coordinate ``coef * PALM_REF_LENGTH``, radial coordinate
  ``coef * HAND_BREADTH``. ``PALM_REF_LENGTH`` places the middle MCP 93 mm from the wrist
  *joint centre* (which lies proximal of the wrist crease that Buchholz measure from);
  ``HAND_BREADTH`` is 86 mm (ANSUR II, between the male 88 and female 78 means). The distal
  coefficients reproduce the knuckle arc (ring 7 mm, little 15 mm proximal of the middle MCP).
* digit segments (MCP-PIP, PIP-DIP, DIP-tip; thumb CMC-MCP, MCP-IP, IP-tip): Buchholz length
  coefficients times ``DIGIT_REF_LENGTH`` = 171 mm, which gives 93 mm from the middle MCP to its
  tip and so a hand length (wrist joint to middle tip) of 186 mm.
* each digit is straight at rest along its rest direction: fan angles index +14 deg, middle 0,
  ring -13, little -26 (rotation about +z); the thumb points forward-radially (35 deg about z),
  tilted 10 deg palmar, and pronated 60 deg about its own axis so that its flexion (about its
  local +y) curls the tip toward the palm and across it (see :data:`THUMB_REST_ANGLES`).
* segment breadths (Sancho-Bru, A3): ``coef * HAND_BREADTH``; thickness (dorsal-palmar) is
  ``DIGIT_THICKNESS_RATIO`` times the breadth.

Shape parameters ``beta`` (10 values, standard-deviation-like units, 0 = adult mean; one unit is
about one population SD of the hand length, 5 %). Entry ``i`` multiplies its quantities by
``1 + SHAPE_UNIT * beta[i]``; entry 0 multiplies every length and width, the others act on top:

====  ==================  ==================================================================
 i    name                scales
====  ==================  ==================================================================
 0    ``scale``           every length and width (joint positions, segment lengths, widths)
 1    ``palm_length``     distal (x) coordinates of the knuckles and the palm mesh
 2    ``palm_breadth``    radial (y) coordinates of the knuckles and the palm mesh
 3    ``palm_thickness``  dorsal-palmar (z) size of the palm mesh (joints unchanged)
 4    ``thumb_length``    the three thumb segment lengths
 5    ``index_length``    the three index segment lengths
 6    ``middle_length``   the three middle segment lengths
 7    ``ring_length``     the three ring segment lengths
 8    ``little_length``   the three little segment lengths
 9    ``digit_breadth``   breadth and thickness of all 15 digit segments
====  ==================  ==================================================================

Internally digits are stored in MANO's joint order (index, middle, little, ring, thumb: MANO joint
``1 + 3 * d + level`` is level 0..2 of digit ``d``).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
import torch

SHAPE_NAMES: tuple[str, ...] = (
    "scale",
    "palm_length",
    "palm_breadth",
    "palm_thickness",
    "thumb_length",
    "index_length",
    "middle_length",
    "ring_length",
    "little_length",
    "digit_breadth",
)
"""Names of the 10 shape parameters, in order."""

NUM_SHAPE = 10
SHAPE_UNIT = 0.05
"""Relative change of a scaled quantity per unit of its shape parameter."""

MANO_DIGITS: tuple[str, ...] = ("index", "middle", "little", "ring", "thumb")
"""Digits in MANO's joint order: digit ``d`` owns MANO joints ``1 + 3 d`` to ``3 + 3 d``."""

TIP_ORDER: tuple[int, ...] = (4, 0, 1, 3, 2)
"""Index into :data:`MANO_DIGITS` of each fingertip in constants order (thumb, index, middle, ring,
little)."""

DIGIT_LENGTH_SHAPE: tuple[int, ...] = (5, 6, 8, 7, 4)
"""Shape parameter that scales the segment lengths of each digit of :data:`MANO_DIGITS`."""

PALM_REF_LENGTH = 0.093 / 0.446
"""Hand-length reference (m) for Buchholz's knuckle coefficients (middle MCP at 93 mm)."""
DIGIT_REF_LENGTH = 0.171
"""Hand-length reference (m) for Buchholz's segment-length coefficients."""
HAND_BREADTH = 0.086
"""Hand breadth at the metacarpal heads (m), between the ANSUR II male and female means."""

KNUCKLE_COEFS: dict[str, tuple[float, float]] = {
    "thumb": (0.073, 0.196),
    "index": (0.447, 0.251),
    "middle": (0.446, 0.0),
    "ring": (0.409, -0.206),
    "little": (0.368, -0.402),
}
"""Buchholz (distal x HL, radial x HB) of each digit's base joint (MCP; thumb CMC)."""

SEGMENT_LENGTH_COEFS: dict[str, tuple[float, float, float]] = {
    "thumb": (0.251, 0.196, 0.158),
    "index": (0.245, 0.143, 0.097),
    "middle": (0.266, 0.170, 0.108),
    "ring": (0.244, 0.165, 0.107),
    "little": (0.204, 0.117, 0.093),
}
"""Buchholz segment lengths (x HL): proximal, middle, distal (to the tip)."""

SEGMENT_BREADTH_COEFS: dict[str, tuple[float, float, float]] = {
    "thumb": (0.26, 0.229, 0.212),
    "index": (0.229, 0.198, 0.176),
    "middle": (0.216, 0.197, 0.180),
    "ring": (0.203, 0.182, 0.168),
    "little": (0.183, 0.165, 0.149),
}
"""Segment breadths (x HB), A3. The thumb metacarpal uses 0.26 instead of the thenar's 0.438:
the rest of the thenar eminence belongs to the palm."""

DIGIT_THICKNESS_RATIO = 0.85
"""Dorsal-palmar thickness of a digit segment over its breadth."""

FAN_ANGLES_DEG: dict[str, float] = {"index": 14.0, "middle": 0.0, "ring": -13.0, "little": -26.0}
"""Rest direction of each finger: rotation about the hand's +z axis (deg), A2 'fan angles'."""

THUMB_REST_ANGLES_DEG: tuple[float, float, float] = (35.0, 10.0, 60.0)
"""Thumb rest frame ``Rz(35) @ Ry(10) @ Rx(-60)`` (deg): pointing forward-radially, tilted 10 deg
toward the palm, pronated 60 deg so its nail faces dorsal-radially and its flexion (local +y)
curls toward the palm (the pulp side, local -z, faces the fingers and the palm)."""

PALM_Z_RANGE: tuple[float, float] = (-0.018, 0.009)
"""Palmar and dorsal surface heights of the palm (m) at the mean shape (joints at z = 0)."""
PALM_PROXIMAL_X = -0.012
"""Proximal (heel) end of the palm (m)."""
PALM_ULNAR_Y: tuple[float, float] = (-0.030, -0.043)
"""Ulnar palm edge (m) at the wrist and at the knuckles."""
PALM_RADIAL_Y: tuple[float, float] = (0.026, 0.031)
"""Radial palm edge (m) at the wrist and at the knuckles."""
PALM_KNUCKLE_MARGIN = 0.002
"""How far the palm reaches beyond the knuckle centres (m)."""


def _rot(axis: str, deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def digit_frame(digit: str) -> np.ndarray:
    """Rest frame of a digit's three joints in the hand frame.

    Args:
        digit: one of ``thumb, index, middle, ring, little``.

    Returns:
        (3, 3) rotation; column 0 is the digit's rest direction, column 1 its flexion axis, column
        2 its abduction axis (pointing out of the nail).
    """
    if digit == "thumb":
        a, b, p = THUMB_REST_ANGLES_DEG
        return _rot("z", a) @ _rot("y", b) @ _rot("x", -p)
    return _rot("z", FAN_ANGLES_DEG[digit])


DIGIT_FRAMES: np.ndarray = np.stack([digit_frame(d) for d in MANO_DIGITS])
"""(5, 3, 3) rest frames of :data:`MANO_DIGITS`."""

JOINT_FRAMES: np.ndarray = np.concatenate([np.eye(3)[None], np.repeat(DIGIT_FRAMES, 3, axis=0)])
"""(16, 3, 3) rest frame of each MANO joint in the hand frame (identity for the wrist)."""


@dataclass(frozen=True)
class Skeleton:
    """Rest skeleton for given shape parameters (torch; leading dims ``(...)`` of the shape).

    Attributes:
        joints: (..., 16, 3) rest joint centres, MANO order, metres (``joints[..., 0] == 0``).
        tips: (..., 5, 3) rest fingertips in :data:`MANO_DIGITS` order, metres.
        lengths: (..., 15) length of the segment that starts at MANO joint ``k + 1``, metres.
        half_breadth: (..., 15) half breadth of each segment (local y), metres.
        half_thickness: (..., 15) half thickness of each segment (local z), metres.
        palm_scale: (..., 3) palm mesh scale factors (x, y, z) relative to the mean.
    """

    joints: torch.Tensor
    tips: torch.Tensor
    lengths: torch.Tensor
    half_breadth: torch.Tensor
    half_thickness: torch.Tensor
    palm_scale: torch.Tensor


@functools.lru_cache(maxsize=16)
def _constants(dtype: torch.dtype, device: torch.device) -> dict[str, torch.Tensor]:
    base = np.array(
        [
            (KNUCKLE_COEFS[d][0] * PALM_REF_LENGTH, KNUCKLE_COEFS[d][1] * HAND_BREADTH)
            for d in MANO_DIGITS
        ]
    )
    lengths = np.array([SEGMENT_LENGTH_COEFS[d] for d in MANO_DIGITS]) * DIGIT_REF_LENGTH
    breadth = np.array([SEGMENT_BREADTH_COEFS[d] for d in MANO_DIGITS]) * HAND_BREADTH
    out = {
        "base": base,  # (5, 2)
        "lengths": lengths,  # (5, 3)
        "half_breadth": 0.5 * breadth,  # (5, 3)
        "dirs": DIGIT_FRAMES[:, :, 0],  # (5, 3)
    }
    return {k: torch.as_tensor(v, dtype=dtype, device=device) for k, v in out.items()}


def rest_skeleton(shape: torch.Tensor) -> Skeleton:
    """The rest skeleton of a hand with shape parameters ``shape``.

    Args:
        shape: (..., 10) shape parameters (see the module docstring).

    Returns:
        The :class:`Skeleton`, with the same leading dims, dtype and device as ``shape``.
    """
    c = _constants(shape.dtype, shape.device)
    f = 1.0 + SHAPE_UNIT * shape  # (..., 10)
    g = f[..., :1]
    lead = shape.shape[:-1]
    base_xy = c["base"] * torch.stack([f[..., 1], f[..., 2]], -1)[..., None, :]  # (..., 5, 2)
    base = torch.cat([base_xy, torch.zeros_like(base_xy[..., :1])], -1) * g[..., None]
    seg_len = c["lengths"] * (f[..., list(DIGIT_LENGTH_SHAPE)] * g)[..., None]  # (..., 5, 3)
    steps = seg_len[..., None] * c["dirs"][:, None, :]  # (..., 5, 3, 3)
    cum = base[..., None, :] + torch.cumsum(steps, dim=-2)  # (..., 5, 3, 3): next joints, tips
    digit_joints = torch.cat([base[..., None, :], cum[..., :2, :]], dim=-2)  # (..., 5, 3, 3)
    joints = torch.cat(
        [torch.zeros(*lead, 1, 3, dtype=shape.dtype, device=shape.device),
         digit_joints.flatten(-3, -2)],
        dim=-2,
    )  # fmt: skip
    half_breadth = c["half_breadth"] * (f[..., 9:10] * g)[..., None]
    return Skeleton(
        joints=joints,
        tips=cum[..., 2, :],
        lengths=seg_len.flatten(-2),
        half_breadth=half_breadth.flatten(-2),
        half_thickness=DIGIT_THICKNESS_RATIO * half_breadth.flatten(-2),
        palm_scale=torch.cat([f[..., 1:2], f[..., 2:3], f[..., 3:4]], -1) * g,
    )


def mean_skeleton_np() -> dict[str, np.ndarray]:
    """The mean-shape skeleton as float64 numpy arrays (same fields as :class:`Skeleton`)."""
    s = rest_skeleton(torch.zeros(NUM_SHAPE, dtype=torch.float64))
    return {k: getattr(s, k).numpy() for k in Skeleton.__dataclass_fields__}
