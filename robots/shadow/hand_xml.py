"""The floating ShadowHand as a ``mujoco.MjSpec`` edited from the gymnasium-robotics model files.

:func:`shadow_hand_spec` edits, in code, the spec of the three original files parsed together as
MuJoCo includes (:func:`robots.shadow.assets.original_spec`, whose one edit to the files' text is
removing the ``robot0:`` name prefix); :func:`shadow_hand_xml` is its MJCF text (``to_xml``).

What is changed from the original ``robot.xml`` / ``shared.xml`` / ``shared_asset.xml``:

- The forearm mount is removed: the ``forearm`` body's meshes, collision mesh and 4 kg inertia are
  dropped and the body becomes a frame (``MjsBody.to_frame``) that places the original ``wrist``
  body in the hand frame; the ``hand mount`` body becomes the world-aligned wrapper body
  ``wrist_base`` (at the world origin, 10 g). The hand starts at the original ``wrist`` body.
- ``wrist_base`` carries an actuated 6-DoF base: slides ``wrist_tx/ty/tz`` along the world axes,
  then hinges ``wrist_rx/ry/rz`` about x, y, z in that order, so that the wrapper's world
  orientation is ``Rx(rx) Ry(ry) Rz(rz)`` and its world position is ``(tx, ty, tz)`` exactly (the
  wrapper body sits at the world origin). The hinges are unlimited. The wrapper's frame is the
  MANO-like hand frame (:mod:`haoi_envs.constants`: x wrist to middle knuckle, y toward the
  thumb, z dorsal): with every wrist joint at zero the hand lies palm down, fingers along +x.
  The hinge pivot is the wrist keypoint (palm origin, on the WRJ0 axis).
- The Shadow's own wrist joints WRJ1 (radial/ulnar deviation) and WRJ0 (flexion) are kept as
  actuated joints: 24 hand joints and 20 original actuators remain, plus 6 base actuators, which
  come first.
- Base actuators are position servos: slides kp 3000 N/m with joint damping 80 N s/m, hinges
  kp 60 N m/rad with damping 1.5 N m s/rad (``shared/notes/contact-physics.md``); the hinge
  targets are unlimited, like the hinges, so unwrapped angles pass through. Finger
  actuators keep the Shadow's gains and force ranges.
- Every hand body has gravity compensation (``gravcomp="1"``); the ``thbase`` axis-angle
  orientation is stored as a quaternion (10 significant digits).
- Collision geoms (class ``DC_Hand``) use ``HAND_CONTYPE``/``HAND_CONAFFINITY`` and the measured
  contact parameters ``CONTACT_DEFAULTS`` (the class default, and every geom of the class that
  does not set its own value); the two 1 mm placeholder boxes of the thumb (which collided with
  everything) no longer collide. The original thumb/finger contact pairs are kept.
- The J1/J0 coupling tendons ``T_*J1c``, all other fixed tendons and the sensors are kept.
- Sites are added: the 21 keypoint sites of :mod:`robots.shadow.keypoints`, ``palm`` (hand-frame
  orientation, palm centre) and ``hand_frame`` (on the wrapper, identity orientation).
- ``user`` data, the ``<size>``/``<visual>`` settings, textures, unused materials and the
  ``robot0:`` name prefix are dropped; mesh files are referenced by absolute path inside the
  installed package.
"""

from __future__ import annotations

import functools
import math
import shlex
from collections.abc import Sequence

import mujoco
import numpy as np

from haoi_envs.mjcf import CONTACT_DEFAULTS, HAND_CONAFFINITY, HAND_CONTYPE
from robots.shadow.assets import original_spec
from robots.shadow.keypoints import KEYPOINT_BODIES, KEYPOINT_SITE_PREFIX

MODEL_NAME = "shadow_hand"
WRAPPER_BODY = "wrist_base"
HAND_FRAME_SITE = "hand_frame"
PALM_SITE = "palm"
WRIST_SLIDES: tuple[str, ...] = ("wrist_tx", "wrist_ty", "wrist_tz")
WRIST_HINGES: tuple[str, ...] = ("wrist_rx", "wrist_ry", "wrist_rz")
WRIST_JOINTS: tuple[str, ...] = WRIST_SLIDES + WRIST_HINGES
WRIST_ACTUATOR_PREFIX = "A_"
WRIST_AXES: tuple[tuple[float, float, float], ...] = ((1, 0, 0), (0, 1, 0), (0, 0, 1))

SLIDE_RANGE = 2.0
"""Wrist slide range (m), symmetric about the world origin."""
SLIDE_KP, SLIDE_DAMPING = 3000.0, 80.0
"""Wrist slide servo gain (N/m) and joint damping (N s/m)."""
HINGE_KP, HINGE_DAMPING = 60.0, 1.5
"""Wrist hinge servo gain (N m/rad) and joint damping (N m s/rad)."""
HINGE_CTRL_RANGE = round(2.0 * math.pi, 11)
"""Wrist hinge target range (rad), symmetric about 0: 2 pi to 12 significant digits, the value the
recorded rollouts were made with. The hinges themselves are unlimited; an unlimited target range
would read as [0, 0] to anything that clips targets to ``actuator_ctrlrange`` (the environments'
wrist targets were frozen at 0)."""
BASE_ARMATURE = 0.001
"""Armature of the six wrist joints (kg m^2 for the hinges, kg for the slides)."""
WRAPPER_MASS, WRAPPER_INERTIA = 0.01, 1e-5
"""Mass (kg) and principal moments of inertia (kg m^2) of the wrapper body."""

IDENTITY_QUAT = (1.0, 0.0, 0.0, 0.0)
QUAT_DIGITS = 10
"""Significant digits of a quaternion resolved from an axis-angle: those of the MJCF text the
recorded rollouts were built from, so that the compiled model is bit-identical to it."""
HAND_QUAT = (0.5, 0.5, 0.5, 0.5)
"""Orientation of the Shadow's body frames in the hand frame (x_s -> y, y_s -> z, z_s -> x)."""
PALM_SITE_QUAT = (0.5, -0.5, -0.5, -0.5)
"""Orientation of the palm site in the Shadow palm body (the inverse of :data:`HAND_QUAT`)."""
PALM_SITE_POS = (0.0, 0.0, 0.05)
"""Palm-centre site, halfway from the wrist keypoint to the knuckles (Shadow palm frame, m)."""
PALM_TO_WRIST_BODY = 0.034
"""Distance (m) from the original ``wrist`` body (WRJ1) to the palm origin (WRJ0)."""
KEYPOINT_SITE_RADIUS, PALM_SITE_RADIUS, HAND_FRAME_SITE_RADIUS = 0.004, 0.005, 0.006
"""Radii (m) of the added (visual-only, group 3) sites."""

MOUNT_BODY, FOREARM_BODY, HAND_BODY = "hand mount", "forearm", "wrist"
COLLISION_CLASS = "DC_Hand"
DROPPED_MESHES = ("forearm", "forearm_cvx")
KEPT_MATERIALS = ("MatColl", "MatViz")
PLACEHOLDER_GEOMS = ("V_thbase", "V_thhub")
SIZE_SETTINGS = (
    "njmax nconmax nstack memory nuserdata nuser_body nuser_jnt nuser_geom nuser_site nuser_cam "
    "nuser_tendon nuser_actuator nuser_sensor"
).split()
"""The ``<size>`` settings, reset to MuJoCo's defaults."""
USER_DATA_LISTS = "bodies joints geoms sites cameras tendons actuators sensors".split()
"""The spec lists whose elements carry ``user`` data."""


def _place(
    element: mujoco.MjsBody | mujoco.MjsFrame, pos: Sequence[float], quat: Sequence[float]
) -> None:
    """Sets an element's position (m) and orientation (unit quaternion w, x, y, z)."""
    element.pos = list(pos)
    element.quat = list(quat)
    element.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT


def _drop_extras(spec: mujoco.MjSpec) -> None:
    """Drops the ``<size>``/``<visual>`` settings, ``user`` data, textures, unused assets."""
    fresh = mujoco.MjSpec()
    for setting in SIZE_SETTINGS:
        setattr(spec, setting, getattr(fresh, setting))
    spec.visual = fresh.visual
    for kind in USER_DATA_LISTS:
        for element in getattr(spec, kind):
            element.userdata = []
    dropped = [
        *spec.textures,
        *(m for m in spec.materials if m.name not in KEPT_MATERIALS),
        *(m for m in spec.meshes if m.name in DROPPED_MESHES),
    ]
    for element in dropped:
        spec.delete(element)


def _contact_values(geom_default: mujoco.MjsGeom) -> dict[str, object]:
    """``HAND_CONTYPE``/``HAND_CONAFFINITY`` and ``CONTACT_DEFAULTS`` as geom attribute values.

    Args:
        geom_default: the class's geom defaults; a vector attribute given in part keeps the rest
            of its entries from it, as in MJCF.
    """
    out: dict[str, object] = {"contype": HAND_CONTYPE, "conaffinity": HAND_CONAFFINITY}
    for item in shlex.split(CONTACT_DEFAULTS):
        key, text = item.split("=", 1)
        values = [float(v) for v in text.split()]
        current = getattr(geom_default, key)
        if np.ndim(current):
            out[key] = values + list(current[len(values) :])
        else:
            out[key] = type(current)(values[0])
    return out


def _collision_contacts(spec: mujoco.MjSpec) -> None:
    """Gives the collision class and its geoms the hand's contact bits and parameters."""
    cls = spec.find_default(COLLISION_CLASS)
    values = _contact_values(cls.geom)
    inherited = {key: np.copy(getattr(cls.geom, key)) for key in values}
    for geom in spec.geoms:
        if geom.classname.name != COLLISION_CLASS:
            continue
        for key, value in values.items():
            if np.array_equal(getattr(geom, key), inherited[key]):  # not set by the geom itself
                setattr(geom, key, value)
    for key, value in values.items():
        setattr(cls.geom, key, value)
    for name in PLACEHOLDER_GEOMS:
        spec.geom(name).contype = spec.geom(name).conaffinity = 0


def _floating_base(spec: mujoco.MjSpec) -> mujoco.MjsBody:
    """Turns the forearm mount into the world-aligned 6-DoF wrapper body holding the hand."""
    forearm = spec.body(FOREARM_BODY)
    for geom in forearm.geoms:
        spec.delete(geom)
    _place(forearm.to_frame(), (-PALM_TO_WRIST_BODY, 0.0, 0.0), HAND_QUAT)
    _place(spec.body(HAND_BODY), (0.0, 0.0, 0.0), IDENTITY_QUAT)
    base = spec.body(MOUNT_BODY)
    base.name = WRAPPER_BODY
    _place(base, (0.0, 0.0, 0.0), IDENTITY_QUAT)
    base.ipos, base.iquat = [0.0, 0.0, 0.0], list(IDENTITY_QUAT)
    base.ialt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
    base.mass, base.inertia = WRAPPER_MASS, [WRAPPER_INERTIA] * 3
    base.fullinertia = [math.nan, 0.0, 0.0, 0.0, 0.0, 0.0]  # unset: to_frame merged the forearm's
    for name, axis in zip(WRIST_JOINTS, WRIST_AXES * 2, strict=True):
        joint = base.add_joint(name=name, axis=list(axis), armature=BASE_ARMATURE)  # a hinge
        if name in WRIST_SLIDES:
            joint.type, joint.range = mujoco.mjtJoint.mjJNT_SLIDE, [-SLIDE_RANGE, SLIDE_RANGE]
            joint.damping[0], joint.limited = SLIDE_DAMPING, mujoco.mjtLimited.mjLIMITED_TRUE
        else:  # unlimited hinge
            joint.damping[0], joint.limited = HINGE_DAMPING, mujoco.mjtLimited.mjLIMITED_FALSE
    _add_site(base, HAND_FRAME_SITE, HAND_FRAME_SITE_RADIUS, (0.2, 0.9, 0.2, 1.0))
    return base


def _add_site(
    body: mujoco.MjsBody,
    name: str,
    radius: float,
    rgba: Sequence[float],
    pos: Sequence[float] = (0.0, 0.0, 0.0),
    quat: Sequence[float] = IDENTITY_QUAT,
) -> None:
    """Adds a visual-only (group 3) sphere site of ``radius`` (m) at ``pos`` (m) in ``body``."""
    site = body.add_site(name=name, pos=list(pos), quat=list(quat), rgba=list(rgba), group=3)
    site.size[0] = radius


def _hand_sites(spec: mujoco.MjSpec) -> None:
    """Adds the keypoint sites (red) and the palm site (blue)."""
    for kp, body_name, pos in KEYPOINT_BODIES:
        body = spec.body(body_name)
        _add_site(body, KEYPOINT_SITE_PREFIX + kp, KEYPOINT_SITE_RADIUS, (0.9, 0.2, 0.2, 1), pos)
    palm, blue = spec.body("palm"), (0.2, 0.2, 0.9, 1.0)
    _add_site(palm, PALM_SITE, PALM_SITE_RADIUS, blue, PALM_SITE_POS, PALM_SITE_QUAT)


def _actuators(spec: mujoco.MjSpec) -> None:
    """Adds the wrist servos, then moves the original actuators after them (same order).

    A spec's elements cannot be reordered: each original actuator is deleted and added again
    with every settable property copied (``plugin`` left out: the Shadow's actuators have none).
    """
    originals = list(spec.actuators)
    for name in WRIST_JOINTS:
        kp, limit = (
            (SLIDE_KP, SLIDE_RANGE) if name in WRIST_SLIDES else (HINGE_KP, HINGE_CTRL_RANGE)
        )
        servo = spec.add_actuator(
            name=WRIST_ACTUATOR_PREFIX + name,
            target=name,
            trntype=mujoco.mjtTrn.mjTRN_JOINT,
            ctrlrange=[-limit, limit],
        )
        servo.set_to_position(kp=kp)
    keys = [
        key
        for key, prop in vars(mujoco.MjsActuator).items()
        if isinstance(prop, property) and prop.fset is not None and key != "plugin"
    ]
    for old in originals:
        values = {key: getattr(old, key) for key in keys}
        values = {k: np.copy(v) if isinstance(v, np.ndarray) else v for k, v in values.items()}
        spec.delete(old)  # arrays copied above: they are views into the deleted element
        new = spec.add_actuator()
        for key, value in values.items():
            setattr(new, key, value)


def _resolve_orientations(spec: mujoco.MjSpec) -> None:
    """Stores every body's alternative orientation (axis-angle, Euler) as a quaternion, its
    components rounded to :data:`QUAT_DIGITS` significant digits."""
    for body in spec.bodies:
        if body.alt.type != mujoco.mjtOrientation.mjORIENTATION_QUAT:
            quat = mujoco.MjSpec.resolve_orientation(
                spec.compiler.degree, spec.compiler.eulerseq, body.alt
            )
            _place(body, body.pos, [float(f"{q:.{QUAT_DIGITS}g}") for q in quat])


@functools.lru_cache(maxsize=1)
def _built_spec() -> mujoco.MjSpec:
    spec = original_spec(MODEL_NAME)
    _drop_extras(spec)
    _resolve_orientations(spec)
    _floating_base(spec)
    for body in spec.bodies[1:]:
        body.gravcomp = 1.0
    _collision_contacts(spec)
    _hand_sites(spec)
    _actuators(spec)
    return spec


def shadow_hand_spec() -> mujoco.MjSpec:
    """The floating ShadowHand as a new spec with unprefixed names (see the module docstring).

    Returns:
        An uncompiled spec, a copy of the one built on first use (about 20 ms); mesh files are
        absolute paths into the installed gymnasium-robotics.
    """
    return _built_spec().copy()


@functools.lru_cache(maxsize=1)
def shadow_hand_xml() -> str:
    """The floating ShadowHand as a standalone MJCF document, with unprefixed names.

    Returns:
        MJCF text of :func:`shadow_hand_spec` (``MjSpec.to_xml``: numbers with 6 significant
        digits, so the document compiles to the spec's model up to that rounding); mesh files are
        absolute paths into the installed gymnasium-robotics.
    """
    return shadow_hand_spec().to_xml()
