"""The floating ShadowHand as MJCF text, generated from the gymnasium-robotics model files.

What is changed from the original ``robot.xml`` / ``shared.xml`` / ``shared_asset.xml``:

- The forearm mount is removed: the ``hand mount`` and ``forearm`` bodies (with the forearm
  meshes, its 4 kg inertia and its collision mesh) are dropped. The hand starts at the original
  ``wrist`` body, which now hangs from a world-aligned wrapper body ``wrist_base``.
- ``wrist_base`` carries an actuated 6-DoF base: slides ``wrist_tx/ty/tz`` along the world axes,
  then hinges ``wrist_rx/ry/rz`` about x, y, z in that order, so that the wrapper's world
  orientation is ``Rx(rx) Ry(ry) Rz(rz)`` and its world position is ``(tx, ty, tz)`` exactly (the
  wrapper body sits at the world origin). The hinges are unlimited. The wrapper's frame is the
  MANO-like hand frame (:mod:`haoi_envs.constants`: x wrist to middle knuckle, y toward the
  thumb, z dorsal): with every wrist joint at zero the hand lies palm down, fingers along +x.
  The hinge pivot is the wrist keypoint (palm origin, on the WRJ0 axis).
- The Shadow's own wrist joints WRJ1 (radial/ulnar deviation) and WRJ0 (flexion) are kept as
  actuated joints: 24 hand joints and 20 original actuators remain, plus 6 base actuators.
- Base actuators are position servos: slides kp 3000 N/m with joint damping 80 N s/m, hinges
  kp 60 N m/rad with damping 1.5 N m s/rad (``shared/notes/contact-physics.md``); the hinge
  targets are unlimited, like the hinges, so unwrapped angles pass through. Finger
  actuators keep the Shadow's gains and force ranges.
- Every hand body has gravity compensation (``gravcomp="1"``).
- Collision geoms (class ``DC_Hand``) use ``HAND_CONTYPE``/``HAND_CONAFFINITY`` and the measured
  contact parameters ``CONTACT_DEFAULTS``; the two 1 mm placeholder boxes of the thumb (which
  collided with everything) no longer collide. The original thumb/finger contact pairs are kept.
- The J1/J0 (middle/distal) coupling tendons ``T_*J1c`` and all other fixed tendons are kept.
- Sites are added: the 21 keypoint sites of :mod:`robots.shadow.keypoints`, ``palm`` (hand-frame
  orientation, palm centre) and ``hand_frame`` (on the wrapper, identity orientation).
- ``user`` data, the ``<size>``/``<visual>`` settings, textures, unused materials and the
  ``robot0:`` name prefix are dropped; mesh files are referenced by absolute path inside the
  installed package.
"""

from __future__ import annotations

import copy
import functools
import math
import shlex
import xml.etree.ElementTree as ET

import numpy as np

from haoi_envs.mjcf import CONTACT_DEFAULTS, HAND_CONAFFINITY, HAND_CONTYPE
from robots.shadow.assets import shadow_asset_paths
from robots.shadow.keypoints import KEYPOINT_BODIES, KEYPOINT_SITE_PREFIX

ORIGINAL_PREFIX = "robot0:"

WRAPPER_BODY = "wrist_base"
HAND_FRAME_SITE = "hand_frame"
PALM_SITE = "palm"
WRIST_SLIDES: tuple[str, ...] = ("wrist_tx", "wrist_ty", "wrist_tz")
WRIST_HINGES: tuple[str, ...] = ("wrist_rx", "wrist_ry", "wrist_rz")
WRIST_JOINTS: tuple[str, ...] = WRIST_SLIDES + WRIST_HINGES
WRIST_ACTUATOR_PREFIX = "A_"
WRIST_AXES: tuple[str, ...] = ("1 0 0", "0 1 0", "0 0 1")

SLIDE_RANGE = 2.0
"""Wrist slide range (m), symmetric about the world origin."""
SLIDE_KP, SLIDE_DAMPING = 3000.0, 80.0
"""Wrist slide servo gain (N/m) and joint damping (N s/m)."""
HINGE_KP, HINGE_DAMPING = 60.0, 1.5
"""Wrist hinge servo gain (N m/rad) and joint damping (N m s/rad)."""
HINGE_CTRL_RANGE = 2.0 * math.pi
"""Wrist hinge target range (rad), symmetric about 0, as the MANO-like hand's. The hinges
themselves are unlimited; an unlimited target range would read as [0, 0] to anything that clips
targets to ``actuator_ctrlrange`` (the environments' wrist targets were frozen at 0)."""
BASE_ARMATURE = 0.001

HAND_QUAT = "0.5 0.5 0.5 0.5"
"""Orientation of the Shadow's body frames in the hand frame (x_s -> y, y_s -> z, z_s -> x)."""
PALM_SITE_QUAT = "0.5 -0.5 -0.5 -0.5"
"""Orientation of the palm site in the Shadow palm body (the inverse of :data:`HAND_QUAT`)."""
PALM_SITE_POS = "0 0 0.05"
"""Palm-centre site, halfway from the wrist keypoint to the knuckles (Shadow palm frame, m)."""
PALM_TO_WRIST_BODY = 0.034
"""Distance (m) from the original ``wrist`` body (WRJ1) to the palm origin (WRJ0)."""

DROPPED_MESHES = ("forearm", "forearm_cvx")
KEPT_MATERIALS = ("MatColl", "MatViz")
PLACEHOLDER_GEOMS = ("V_thbase", "V_thhub")


def _strip(name: str) -> str:
    return name.replace(ORIGINAL_PREFIX, "")


def _contact_attributes() -> dict[str, str]:
    """The ``CONTACT_DEFAULTS`` attribute string as a dict."""
    out = {}
    for item in shlex.split(CONTACT_DEFAULTS):
        key, value = item.split("=", 1)
        out[key] = value
    return out


def _drop_user(elem: ET.Element) -> None:
    for e in elem.iter():
        e.attrib.pop("user", None)


def _axisangle_to_quat(text: str) -> str:
    """MJCF ``axisangle`` (radians) as a ``quat`` string (w, x, y, z)."""
    x, y, z, a = (float(v) for v in text.split())
    axis = np.array([x, y, z]) / np.linalg.norm([x, y, z])
    q = np.concatenate([[np.cos(a / 2)], np.sin(a / 2) * axis])
    return " ".join(f"{v:.10g}" for v in q)


def _hand_body(robot: ET.Element) -> ET.Element:
    """The original ``wrist`` body, adapted (see the module docstring)."""
    wrist = next(b for b in robot.iter("body") if b.get("name") == ORIGINAL_PREFIX + "wrist")
    wrist = copy.deepcopy(wrist)
    _drop_user(wrist)
    wrist.set("childclass", ORIGINAL_PREFIX + "asset_class")
    wrist.set("pos", f"{-PALM_TO_WRIST_BODY:g} 0 0")
    wrist.set("quat", HAND_QUAT)
    bodies = {_strip(b.get("name", "")): b for b in wrist.iter("body")}
    for body in bodies.values():
        body.set("gravcomp", "1")
        if "axisangle" in body.attrib:
            body.set("quat", _axisangle_to_quat(body.attrib.pop("axisangle")))
    for geom in wrist.iter("geom"):
        if _strip(geom.get("name", "")) in PLACEHOLDER_GEOMS:
            geom.set("contype", "0")
            geom.set("conaffinity", "0")
    for kp, body_name, pos in KEYPOINT_BODIES:
        ET.SubElement(
            bodies[body_name],
            "site",
            name=KEYPOINT_SITE_PREFIX + kp,
            pos=" ".join(f"{v:g}" for v in pos),
            size="0.004",
            rgba="0.9 0.2 0.2 1",
            group="3",
        )
    ET.SubElement(
        bodies["palm"],
        "site",
        name=PALM_SITE,
        pos=PALM_SITE_POS,
        quat=PALM_SITE_QUAT,
        size="0.005",
        rgba="0.2 0.2 0.9 1",
        group="3",
    )
    return wrist


def _wrapper(hand: ET.Element) -> ET.Element:
    """The world-aligned 6-DoF wrapper body holding the hand."""
    base = ET.Element("body", name=WRAPPER_BODY, pos="0 0 0", gravcomp="1")
    ET.SubElement(base, "inertial", pos="0 0 0", mass="0.01", diaginertia="1e-5 1e-5 1e-5")
    for name, axis in zip(WRIST_SLIDES, WRIST_AXES, strict=True):
        ET.SubElement(
            base,
            "joint",
            name=name,
            type="slide",
            axis=axis,
            limited="true",
            range=f"{-SLIDE_RANGE:g} {SLIDE_RANGE:g}",
            damping=f"{SLIDE_DAMPING:g}",
            armature=f"{BASE_ARMATURE:g}",
        )
    for name, axis in zip(WRIST_HINGES, WRIST_AXES, strict=True):
        ET.SubElement(
            base,
            "joint",
            name=name,
            type="hinge",
            axis=axis,
            limited="false",
            damping=f"{HINGE_DAMPING:g}",
            armature=f"{BASE_ARMATURE:g}",
        )
    ET.SubElement(base, "site", name=HAND_FRAME_SITE, size="0.006", rgba="0.2 0.9 0.2 1", group="3")
    base.append(hand)
    return base


def _wrist_actuators() -> list[ET.Element]:
    out = []
    for name in WRIST_SLIDES:
        out.append(
            ET.Element(
                "position",
                name=WRIST_ACTUATOR_PREFIX + name,
                joint=name,
                kp=f"{SLIDE_KP:g}",
                ctrlrange=f"{-SLIDE_RANGE:g} {SLIDE_RANGE:g}",
            )
        )
    for name in WRIST_HINGES:  # unlimited hinges; targets within one turn either way
        out.append(
            ET.Element(
                "position",
                name=WRIST_ACTUATOR_PREFIX + name,
                joint=name,
                kp=f"{HINGE_KP:g}",
                ctrlrange=f"{-HINGE_CTRL_RANGE:.12g} {HINGE_CTRL_RANGE:.12g}",
            )
        )
    return out


@functools.lru_cache(maxsize=1)
def shadow_hand_xml() -> str:
    """The floating ShadowHand as a standalone MJCF document, with unprefixed names.

    Returns:
        MJCF text; mesh files are absolute paths into the installed gymnasium-robotics.
    """
    paths = shadow_asset_paths()
    robot = ET.parse(paths.robot_xml).getroot()
    shared = ET.parse(paths.shared_xml).getroot()
    shared_asset = ET.parse(paths.shared_asset_xml).getroot()

    root = ET.Element("mujoco", model="shadow_hand")
    ET.SubElement(root, "compiler", angle="radian", autolimits="true")

    default = copy.deepcopy(shared.find("default"))
    assert default is not None
    for cls in default.iter("default"):
        if cls.get("class") == ORIGINAL_PREFIX + "DC_Hand":
            geom = cls.find("geom")
            assert geom is not None
            geom.set("contype", str(HAND_CONTYPE))
            geom.set("conaffinity", str(HAND_CONAFFINITY))
            geom.attrib.update(_contact_attributes())
    root.append(default)

    asset = ET.SubElement(root, "asset")
    for mat in shared_asset.iter("material"):
        if _strip(mat.get("name", "")) in KEPT_MATERIALS:
            asset.append(copy.deepcopy(mat))
    for mesh in shared_asset.iter("mesh"):
        if _strip(mesh.get("name", "")) in DROPPED_MESHES:
            continue
        mesh = copy.deepcopy(mesh)
        mesh.set("file", str(paths.mesh_dir / mesh.get("file", "")))
        asset.append(mesh)

    worldbody = ET.SubElement(root, "worldbody")
    worldbody.append(_wrapper(_hand_body(robot)))

    for section in ("contact", "tendon", "sensor"):
        elem = shared.find(section)
        if elem is not None:
            elem = copy.deepcopy(elem)
            _drop_user(elem)
            root.append(elem)

    actuator = ET.SubElement(root, "actuator")
    for act in _wrist_actuators():
        actuator.append(act)
    original = shared.find("actuator")
    assert original is not None
    for act in original:
        act = copy.deepcopy(act)
        act.attrib.pop("user", None)
        actuator.append(act)

    return _strip(ET.tostring(root, encoding="unicode"))
