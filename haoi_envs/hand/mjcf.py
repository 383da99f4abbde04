"""The MANO-like hand as a MuJoCo body tree (an :class:`~haoi_envs.mjcf.MjcfFragment`).

The kinematics equal the torch model's exactly: the palm body sits at the world origin with
slides x, y, z along the world axes then hinges x, y, z (so the palm orientation is
``euler_xyz_to_matrix(hinges)`` and the wrist position is the slide values); each digit's joint
bodies carry the digit's rest frame (:data:`~haoi_envs.hand.anatomy.DIGIT_FRAMES`) and the hinges
of :data:`~haoi_envs.hand.hinges.HINGE_NAMES` in their product order, so the 21 keypoint sites
coincide with ``ManoLikeHand.keypoints(rot, hinges_to_pose(angles), trans, shape)``.

Physics (``shared/notes/contact-physics.md``): collision capsules per digit segment, a box and
three knuckle capsules for the palm, ``HAND_CONTYPE``/``HAND_CONAFFINITY`` and
``CONTACT_DEFAULTS``; gravity compensation on every body; total mass :data:`HAND_MASS` at the mean
shape (uniform density, scaling with volume); position actuators with the measured gains.

Looks: the 778-vertex template mesh of the hand's shape as a MuJoCo skin deformed by the bodies
(:mod:`haoi_envs.hand.skin`, visual only), with the collision geoms in
:data:`~haoi_envs.mjcf.COLLISION_GEOM_GROUP`, which renders off by default. ``show_collision``
keeps the geoms visible (group 0) under a translucent skin; ``skin=False`` gives the bare
capsule hand. Neither changes any physics.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import torch

from haoi_envs.constants import KEYPOINT_NAMES, MANO16_TO_21, MANO_JOINT_NAMES
from haoi_envs.errors import InvalidArgumentError
from haoi_envs.geometry.rotations import (
    axis_angle_to_matrix_np,
    euler_xyz_to_matrix_np,
    matrix_to_axis_angle_np,
    matrix_to_euler_xyz_np,
    matrix_to_quat_wxyz_np,
)
from haoi_envs.hand import anatomy
from haoi_envs.hand import skin as hand_skin
from haoi_envs.hand.hinges import (
    HINGE_AXES,
    HINGE_JOINTS,
    HINGE_LIMITS,
    HINGE_NAMES,
    clip_hinges,
    hinges_to_pose,
    pose_to_hinges,
)
from haoi_envs.mjcf import (
    COLLISION_GEOM_GROUP,
    CONTACT_DEFAULTS,
    HAND_CONAFFINITY,
    HAND_CONTYPE,
    MjcfFragment,
)
from haoi_envs.scene import SceneElement, check_prefix, fragment_spec

WRIST_JOINTS: tuple[str, ...] = (
    "wrist_x",
    "wrist_y",
    "wrist_z",
    "wrist_rx",
    "wrist_ry",
    "wrist_rz",
)
"""Wrist joint names (without prefix): world-axis slides x, y, z then hinges x, y, z."""
SLIDE_RANGE = 2.0
"""Wrist slide range (m), symmetric about the world origin."""
HINGE_RANGE = 2.0 * math.pi
"""Wrist hinge range (rad), symmetric (room to unwrap angles)."""
SLIDE_KP, SLIDE_DAMPING = 3000.0, 80.0
"""Wrist slide servo gain (N/m) and joint damping (N s/m)."""
WRIST_HINGE_KP, WRIST_HINGE_DAMPING = 60.0, 1.5
"""Wrist hinge servo gain (N m/rad) and joint damping (N m s/rad)."""
WRIST_ARMATURE = 1e-3
FINGER_KP, FINGER_DAMPING = 5.0, 0.05
"""Finger servo gain (N m/rad) and joint damping (N m s/rad, about critical with the armature)."""
THUMB_KP, THUMB_DAMPING = 15.0, 0.1
"""Thumb servo gain (N m/rad) and joint damping (N m s/rad)."""
FINGER_ARMATURE = 2e-4
HAND_MASS = 0.4
"""Total mass (kg) of the mean-shape hand."""
GEOM_RGBA = "0.86 0.68 0.58 1"
"""Colour of the collision geoms where they are shown (the skin's is
:data:`haoi_envs.hand.skin.SKIN_RGBA`)."""

DIGIT_ORDER: tuple[str, ...] = ("thumb", "index", "middle", "ring", "little")
"""Digits in body (and so qpos) order, matching :data:`HINGE_NAMES`."""

BARE_CLASS_PREFIX = "hand_"
"""Default class prefix of the unprefixed hand spec (``main`` is MuJoCo's root class)."""

_AXIS_TEXT = {"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}
_KEYPOINT_OF_JOINT = {j: MANO16_TO_21.index(j) for j in range(16)}


@dataclass(frozen=True)
class HandMjcf:
    """The hand's MJCF fragment and the (prefixed) names of its elements.

    Attributes:
        fragment: the MJCF pieces to pass to :func:`haoi_envs.mjcf.compose_scene`.
        wrist_joint_names: 6 joints: slides x, y, z (world axes) then hinges x, y, z.
        finger_joint_names: 21 hinges in :data:`HINGE_NAMES` order.
        actuator_names: 27 position actuators: the 6 wrist joints then the 21 fingers.
        site_names: 21 keypoint sites in MANO-21 order (``{prefix}kp_{KEYPOINT_NAMES[i]}``).
        palm_site: a site at the centre of the palmar surface; its z axis points out of the palm
            (the hand's -z), its x axis along the hand's +x.
        geom_names: every geom (all are collision capsules/boxes).
        body_names: every body, palm first.
        skin_name: the skin (in ``fragment.deformable``), or ``None`` without one.
    """

    fragment: MjcfFragment
    wrist_joint_names: tuple[str, ...]
    finger_joint_names: tuple[str, ...]
    actuator_names: tuple[str, ...]
    site_names: tuple[str, ...]
    palm_site: str
    geom_names: tuple[str, ...]
    body_names: tuple[str, ...]
    skin_name: str | None = None


def _f(x: float) -> str:
    return f"{float(x):.12g}"


def _v(xs: np.ndarray) -> str:
    return " ".join(_f(x) for x in np.asarray(xs).reshape(-1))


def _skeleton(shape: np.ndarray | None) -> dict[str, np.ndarray]:
    s = np.zeros(anatomy.NUM_SHAPE) if shape is None else np.asarray(shape, dtype=np.float64)
    if s.shape != (anatomy.NUM_SHAPE,):
        raise InvalidArgumentError(f"shape: expected shape ({anatomy.NUM_SHAPE},), got {s.shape}")
    sk = anatomy.rest_skeleton(torch.as_tensor(s))
    return {k: getattr(sk, k).numpy() for k in anatomy.Skeleton.__dataclass_fields__}


@dataclass(frozen=True)
class _Geom:
    body: int  # MANO joint of the body
    name: str
    kind: str  # "capsule" or "box"
    attrs: str
    volume: float


def _digit_radius(sk: dict[str, np.ndarray], k: int) -> float:
    return 0.5 * (sk["half_breadth"][k - 1] + sk["half_thickness"][k - 1])


def _geoms(sk: dict[str, np.ndarray]) -> list[_Geom]:
    """Collision geoms of the hand (positions in their body frames)."""
    out = []
    sx, sy, sz = sk["palm_scale"]
    joints = sk["joints"]
    z_lo, z_hi = (z * sz for z in anatomy.PALM_Z_RANGE)
    zc, hz = 0.5 * (z_lo + z_hi), 0.5 * (z_hi - z_lo)
    x0 = anatomy.PALM_PROXIMAL_X * sx
    x1 = joints[7, 0] + 0.003 * sx  # to just past the little MCP
    y0 = anatomy.PALM_ULNAR_Y[1] * sy * 0.92
    y1 = anatomy.PALM_RADIAL_Y[1] * sy * 0.94
    half = np.array([0.5 * (x1 - x0), 0.5 * (y1 - y0), hz])
    centre = np.array([0.5 * (x0 + x1), 0.5 * (y0 + y1), zc])
    out.append(_Geom(0, "palm", "box", f'pos="{_v(centre)}" size="{_v(half)}"',
                     float(np.prod(2 * half))))  # fmt: skip
    for name, (a, b) in (("knuckles_ulnar", (7, 10)), ("knuckles_mid", (10, 4)),
                         ("knuckles_radial", (4, 1))):  # fmt: skip
        pa, pb = joints[a].copy(), joints[b].copy()
        pa[2] = pb[2] = zc
        r = 0.9 * hz
        length = float(np.linalg.norm(pb - pa))
        out.append(_Geom(0, name, "capsule", f'fromto="{_v(pa)} {_v(pb)}" size="{_f(r)}"',
                         math.pi * r * r * length + 4.0 / 3.0 * math.pi * r**3))  # fmt: skip
    children = {k for k in range(1, 16)}
    tips = {3, 6, 9, 12, 15}
    for k in sorted(children):
        r = _digit_radius(sk, k)
        length = float(sk["lengths"][k - 1])
        end = length - r if k in tips else length
        out.append(_Geom(k, MANO_JOINT_NAMES[k], "capsule",
                         f'fromto="0 0 0 {_f(end)} 0 0" size="{_f(r)}"',
                         math.pi * r * r * end + 4.0 / 3.0 * math.pi * r**3))  # fmt: skip
    return out


def _mean_volume() -> float:
    return sum(g.volume for g in _geoms(_skeleton(None)))


def _default_xml(p: str, density: float, geom_group: int) -> str:
    slide, hinge = (
        f"{-SLIDE_RANGE:.12g} {SLIDE_RANGE:.12g}",
        f"{-HINGE_RANGE:.12g} {HINGE_RANGE:.12g}",
    )
    return f"""<default class="{p}main">
  <joint type="hinge" limited="true" damping="{FINGER_DAMPING:g}" armature="{FINGER_ARMATURE:g}"/>
  <geom contype="{HAND_CONTYPE}" conaffinity="{HAND_CONAFFINITY}" {CONTACT_DEFAULTS}
        density="{density:.12g}" rgba="{GEOM_RGBA}" group="{geom_group}"/>
  <site type="sphere" size="0.004" rgba="0.9 0.2 0.2 1" group="3"/>
  <default class="{p}wrist_slide">
    <joint type="slide" range="{slide}" damping="{SLIDE_DAMPING:g}" armature="{WRIST_ARMATURE:g}"/>
  </default>
  <default class="{p}wrist_hinge">
    <joint type="hinge" range="{hinge}" damping="{WRIST_HINGE_DAMPING:g}"
           armature="{WRIST_ARMATURE:g}"/>
  </default>
  <default class="{p}thumb">
    <joint damping="{THUMB_DAMPING:g}"/>
  </default>
</default>"""


def build_hand_fragment(
    shape: np.ndarray | None = None,
    prefix: str = "hand/",
    *,
    skin: bool = True,
    show_collision: bool = False,
) -> HandMjcf:
    """Builds the hand's MJCF fragment.

    Args:
        shape: (10,) shape parameters (``None``: the adult mean hand).
        prefix: prefix of every body, joint, geom, site, actuator, skin and default class name.
        skin: add the 778-vertex skin (``{prefix}skin``) and hide the collision geoms in renders
            (geom group :data:`~haoi_envs.mjcf.COLLISION_GEOM_GROUP`); ``False``: no skin, the
            collision geoms are what renders show.
        show_collision: with the skin, render the collision geoms too (group 0) and the skin
            translucent (alpha :data:`~haoi_envs.hand.skin.SKIN_DEBUG_ALPHA`), for debugging.

    Returns:
        The :class:`HandMjcf`.

    Raises:
        InvalidArgumentError: ``shape`` is not (10,).
    """
    return _hand_mjcf(shape, prefix, prefix, skin=skin, show_collision=show_collision)


def build_hand_element(
    shape: np.ndarray | None = None,
    prefix: str = "hand/",
    *,
    skin: bool = True,
    show_collision: bool = False,
) -> tuple[SceneElement, HandMjcf]:
    """The hand as a scene element (its spec without a prefix, attached under ``prefix``).

    Args:
        shape, prefix, skin, show_collision: as :func:`build_hand_fragment`.

    Returns:
        The :class:`~haoi_envs.scene.SceneElement` and the :class:`HandMjcf` of the names the hand
        has in a scene (all with ``prefix``; its ``fragment`` is the unprefixed MJCF the spec is
        read from).

    Raises:
        InvalidArgumentError: ``shape`` is not (10,) or ``prefix`` is empty.
    """
    check_prefix(prefix)
    bare = _hand_mjcf(shape, "", BARE_CLASS_PREFIX, skin=skin, show_collision=show_collision)
    element = SceneElement(fragment_spec(bare.fragment, model_name="hand"), prefix)

    def pre(names: tuple[str, ...]) -> tuple[str, ...]:
        return tuple(prefix + n for n in names)

    names = dataclasses.replace(
        bare,
        wrist_joint_names=pre(bare.wrist_joint_names),
        finger_joint_names=pre(bare.finger_joint_names),
        actuator_names=pre(bare.actuator_names),
        site_names=pre(bare.site_names),
        palm_site=prefix + bare.palm_site,
        geom_names=pre(bare.geom_names),
        body_names=pre(bare.body_names),
        skin_name=None if bare.skin_name is None else prefix + bare.skin_name,
    )
    return element, names


def _hand_mjcf(
    shape: np.ndarray | None, p: str, c: str, *, skin: bool, show_collision: bool
) -> HandMjcf:
    """:func:`build_hand_fragment` with element names prefixed by ``p`` and default class names
    by ``c`` (the top class is ``f"{c}main"``)."""
    sk = _skeleton(shape)
    density = HAND_MASS / _mean_volume()
    geom_group = COLLISION_GEOM_GROUP if skin and not show_collision else 0
    geoms = _geoms(sk)
    wrist_names = tuple(p + n for n in WRIST_JOINTS)
    finger_names = tuple(p + n for n in HINGE_NAMES)
    site_names = tuple(f"{p}kp_{n}" for n in KEYPOINT_NAMES)
    palm_site = f"{p}palm"
    body_names = [f"{p}palm"]

    def geom_xml(g: _Geom) -> str:
        return f'<geom name="{p}{g.name}" type="{g.kind}" {g.attrs}/>'

    def site_xml(kp: int, pos: np.ndarray) -> str:
        return f'<site name="{site_names[kp]}" pos="{_v(pos)}"/>'

    def digit_xml(digit: str) -> str:
        d = anatomy.MANO_DIGITS.index(digit)
        frame_q = matrix_to_quat_wxyz_np(anatomy.DIGIT_FRAMES[d])
        cls = f' childclass="{c}thumb"' if digit == "thumb" else ""
        opened, closing = [], []
        for level in range(3):
            k = 1 + 3 * d + level
            if level == 0:
                place = f'pos="{_v(sk["joints"][k])}" quat="{_v(frame_q)}"{cls}'
            else:
                place = f'pos="{_f(sk["lengths"][k - 2])} 0 0"'
            name = f"{p}{MANO_JOINT_NAMES[k]}"
            body_names.append(name)
            lines = [f'<body name="{name}" {place} gravcomp="1">']
            for i, (h, j) in enumerate(zip(HINGE_NAMES, HINGE_JOINTS, strict=True)):
                if j == MANO_JOINT_NAMES[k]:
                    lines.append(
                        f'<joint name="{p}{h}" axis="{_AXIS_TEXT[HINGE_AXES[i]]}" '
                        f'range="{_f(HINGE_LIMITS[i, 0])} {_f(HINGE_LIMITS[i, 1])}"/>'
                    )
            lines.extend(geom_xml(g) for g in geoms if g.body == k)
            lines.append(site_xml(_KEYPOINT_OF_JOINT[k], np.zeros(3)))
            if level == 2:
                tip_kp = KEYPOINT_NAMES.index(f"{digit}_tip")
                lines.append(site_xml(tip_kp, np.array([sk["lengths"][k - 1], 0.0, 0.0])))
            opened.append("\n".join(lines))
            closing.append("</body>")
        return "\n".join(opened) + "\n" + "\n".join(closing)

    _, sy, sz = sk["palm_scale"]
    palm_centre = np.array(
        [
            0.5 * sk["joints"][4, 0],
            0.5 * (anatomy.PALM_ULNAR_Y[1] + anatomy.PALM_RADIAL_Y[1]) * sy,
            anatomy.PALM_Z_RANGE[0] * sz,
        ]
    )
    palm_lines = [
        f'<body name="{p}palm" pos="0 0 0" childclass="{c}main" gravcomp="1">',
        *(f'<joint name="{wrist_names[i]}" class="{c}wrist_slide" axis="{_AXIS_TEXT[a]}"/>'
          for i, a in enumerate("xyz")),
        *(f'<joint name="{wrist_names[3 + i]}" class="{c}wrist_hinge" axis="{_AXIS_TEXT[a]}"/>'
          for i, a in enumerate("xyz")),
        *(geom_xml(g) for g in geoms if g.body == 0),
        site_xml(0, np.zeros(3)),
        f'<site name="{palm_site}" pos="{_v(palm_centre)}" quat="0 1 0 0" size="0.006" '
        'rgba="0.2 0.2 0.9 1"/>',
        *(digit_xml(d) for d in DIGIT_ORDER),
        "</body>",
    ]  # fmt: skip

    actuator_names = tuple(f"{p}act_{n}" for n in (*WRIST_JOINTS, *HINGE_NAMES))
    acts = []
    for i, joint in enumerate((*wrist_names, *finger_names)):
        if i < 3:
            kp, lo, hi = SLIDE_KP, -SLIDE_RANGE, SLIDE_RANGE
        elif i < 6:
            kp, lo, hi = WRIST_HINGE_KP, -HINGE_RANGE, HINGE_RANGE
        else:
            h = i - 6
            kp = THUMB_KP if HINGE_NAMES[h].startswith("thumb") else FINGER_KP
            lo, hi = HINGE_LIMITS[h]
        acts.append(
            f'<position name="{actuator_names[i]}" joint="{joint}" kp="{kp:g}" '
            f'ctrlrange="{_f(lo)} {_f(hi)}"/>'
        )
    skin_name = f"{p}skin" if skin else None
    deformable = ""
    if skin_name is not None:
        rgba = hand_skin.SKIN_RGBA
        if show_collision:
            rgba = (*rgba[:3], hand_skin.SKIN_DEBUG_ALPHA)
        deformable = hand_skin.skin_xml(
            hand_skin.hand_skin(shape), skin_name, hand_skin.bone_body_names(p), rgba=rgba
        )
    fragment = MjcfFragment(
        worldbody="\n".join(palm_lines),
        default=_default_xml(c, density, geom_group),
        actuator="\n".join(acts),
        deformable=deformable,
    )
    return HandMjcf(
        fragment=fragment,
        wrist_joint_names=wrist_names,
        finger_joint_names=finger_names,
        actuator_names=actuator_names,
        site_names=site_names,
        palm_site=palm_site,
        geom_names=tuple(f"{p}{g.name}" for g in geoms),
        body_names=tuple(body_names),
        skin_name=skin_name,
    )


def params_to_qpos(
    rot: np.ndarray, trans: np.ndarray, pose: np.ndarray, *, clip: bool = False
) -> np.ndarray:
    """MuJoCo joint positions of the hand for MANO parameters.

    Args:
        rot: (..., 3) axis-angle global rotation.
        trans: (..., 3) wrist position, metres.
        pose: (..., 45) axis-angle (or (..., 90) 6D) pose; projected onto the 21 hinges with
            :func:`~haoi_envs.hand.hinges.pose_to_hinges` (exact for hinge-generated poses).
        clip: clamp the hinge angles to :data:`HINGE_LIMITS`.

    Returns:
        (..., 27) qpos of the hand's joints: slides x, y, z, hinges x, y, z (Euler xyz), then
        the 21 hinges in :data:`HINGE_NAMES` order (float64).

    Raises:
        InvalidArgumentError: wrong shapes.
    """
    rot = np.asarray(rot, dtype=np.float64)
    trans = np.asarray(trans, dtype=np.float64)
    if rot.shape[-1:] != (3,) or trans.shape != rot.shape:
        raise InvalidArgumentError(
            f"rot, trans: expected shapes (..., 3) and (..., 3) alike, got {rot.shape} and "
            f"{trans.shape}"
        )
    hinges = pose_to_hinges(np.asarray(pose, dtype=np.float64))
    if hinges.shape[:-1] != rot.shape[:-1]:
        raise InvalidArgumentError(
            f"pose: expected shape {(*rot.shape[:-1], 45)}, got {np.shape(pose)}"
        )
    if clip:
        hinges = clip_hinges(hinges)
    euler = matrix_to_euler_xyz_np(axis_angle_to_matrix_np(rot))
    return np.concatenate([trans, euler, hinges], -1)


def continuous_wrist_angles(euler: np.ndarray) -> np.ndarray:
    """Wrist Euler angles of a sequence made continuous in time.

    Each frame's rotation has two Euler-xyz solutions, ``(a, b, c)`` and
    ``(a + pi, pi - b, c + pi)``, each up to whole turns; frame by frame this keeps the one
    nearest the previous frame's, so a tracked wrist never spins the long way round between
    frames of a smooth rotation (the hinges' range, +-2 pi, leaves room).

    Args:
        euler: (T, 3) Euler xyz angles, rad (e.g. ``params_to_qpos(...)[:, 3:6]``).

    Returns:
        (T, 3) the same rotations, continuous.
    """
    e = np.asarray(euler, dtype=np.float64)
    out = e.copy()
    two_pi = 2.0 * math.pi
    for t in range(1, len(e)):
        prev = out[t - 1]
        best, cost = e[t], math.inf
        for cand in (e[t], np.array([e[t, 0] + math.pi, math.pi - e[t, 1], e[t, 2] + math.pi])):
            c = cand + two_pi * np.round((prev - cand) / two_pi)
            d = float(np.abs(c - prev).sum())
            if d < cost:
                best, cost = c, d
        out[t] = best
    return out


def qpos_to_params(qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """MANO parameters of hand joint positions (the inverse of :func:`params_to_qpos`).

    Args:
        qpos: (..., 27) the hand's joint positions (wrist slides, wrist hinges, 21 hinges).

    Returns:
        ``(rot (..., 3) axis-angle, trans (..., 3) metres, pose (..., 45) axis-angle)``, float64.

    Raises:
        InvalidArgumentError: ``qpos`` is not (..., 27).
    """
    q = np.asarray(qpos, dtype=np.float64)
    if q.ndim < 1 or q.shape[-1] != 27:
        raise InvalidArgumentError(f"qpos: expected shape (..., 27), got {q.shape}")
    rot = matrix_to_axis_angle_np(euler_xyz_to_matrix_np(q[..., 3:6]))
    return rot, q[..., :3].copy(), hinges_to_pose(q[..., 6:])
